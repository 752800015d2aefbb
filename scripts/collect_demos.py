#!/usr/bin/env python
"""`python scripts/collect_demos.py ...` in a checkout is `iris-collect ...`: iris_vision/scripts/collect_demos.py."""

import sys

from iris_vision.scripts.collect_demos import main

if __name__ == "__main__":
    sys.exit(main())
