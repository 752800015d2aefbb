#!/usr/bin/env python
"""`python scripts/camera_geometry.py ...` in a checkout is `iris-camera-geometry ...`: iris_vision/scripts/camera_geometry.py."""

import sys

from iris_vision.scripts.camera_geometry import main

if __name__ == "__main__":
    sys.exit(main())
