"""The companion process: the only room where MAVLink meets the planner.

pymavlink picks MAVLink 1 or 2 from the MAVLINK20 environment variable when a dialect is
loaded; the companion speaks MAVLink 2 (signing, mission_type, extensions), so it is set here,
before any companion module imports pymavlink.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
