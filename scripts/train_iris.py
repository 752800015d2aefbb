#!/usr/bin/env python
"""`python scripts/train_iris.py ...` in a checkout is `iris-train ...`: iris_vision/scripts/train_iris.py."""

import sys

from iris_vision.scripts.train_iris import main

if __name__ == "__main__":
    sys.exit(main())
