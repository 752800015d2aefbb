#!/usr/bin/env python
"""`python scripts/evaluate.py ...` in a checkout is `iris-evaluate ...`: iris_vision/scripts/evaluate.py."""

import sys

from iris_vision.scripts.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
