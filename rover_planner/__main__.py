import sys

from rover_planner.cli import main

sys.exit(main())
