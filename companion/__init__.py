"""The companion process: the only room where MAVLink meets the planner.

pymavlink picks MAVLink 1 or 2 from the MAVLINK20 environment variable when a dialect is
loaded; the companion speaks MAVLink 2 (signing, mission_type, extensions), so it is set here,
before any companion module imports pymavlink. `pymavlink.mavutil` also loads the dialect
named by MAVLINK_DIALECT at import ("all" when unset, about 5 MB of message classes the
companion never uses: every connection it opens asks for ardupilotmega), so that defaults to
ardupilotmega here too.
"""

import os

os.environ.setdefault("MAVLINK20", "1")
os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")
