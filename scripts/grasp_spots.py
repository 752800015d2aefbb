#!/usr/bin/env python
"""`python scripts/grasp_spots.py ...` in a checkout is `iris-grasp-spots ...`: iris_vision/scripts/grasp_spots.py."""

import sys

from iris_vision.scripts.grasp_spots import main

if __name__ == "__main__":
    sys.exit(main())
