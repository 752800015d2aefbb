#!/usr/bin/env python
"""`python scripts/encode_landmarks.py ...` in a checkout is `iris-encode ...`: iris_vision/scripts/encode_landmarks.py."""

import sys

from iris_vision.scripts.encode_landmarks import main

if __name__ == "__main__":
    sys.exit(main())
