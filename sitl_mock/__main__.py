"""`python -m sitl_mock`: the same as `rover-planner sim`."""

import sys

from sitl_mock.cli import main

sys.exit(main())
