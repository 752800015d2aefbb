#!/usr/bin/env python
"""`python scripts/pretrain_landmarks.py ...` in a checkout is `iris-pretrain ...`: iris_vision/scripts/pretrain_landmarks.py."""

import sys

from iris_vision.scripts.pretrain_landmarks import main

if __name__ == "__main__":
    sys.exit(main())
