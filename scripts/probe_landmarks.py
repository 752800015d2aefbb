#!/usr/bin/env python
"""`python scripts/probe_landmarks.py ...` in a checkout is `iris-probe ...`: iris_vision/scripts/probe_landmarks.py."""

import sys

from iris_vision.scripts.probe_landmarks import main

if __name__ == "__main__":
    sys.exit(main())
