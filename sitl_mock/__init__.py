"""The bundled mock rover autopilot: the world, its physics and its MAVLink endpoint.

It never imports `planner` or `companion`: it is the world, not the planner's friend.
"""
