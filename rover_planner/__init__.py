"""The `rover-planner` console front end: subcommands that tie planner, companion and sim together.

This package owns no planning math, no MAVLink and no world physics; it parses arguments,
reads and writes files, and starts the rooms that do the work.
"""
