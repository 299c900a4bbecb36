"""`python -m planner ...` is `rover-planner plan ...`."""
import sys

from rover_planner.cli import main

sys.exit(main(["plan", *sys.argv[1:]]))
