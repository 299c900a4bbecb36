"""`python -m companion ...` = `rover-planner companion ...`."""

import sys

from rover_planner.cli import main

if __name__ == "__main__":
    sys.exit(main(["companion", *sys.argv[1:]]))
