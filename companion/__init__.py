"""The companion process: the only room where MAVLink meets the planner."""
