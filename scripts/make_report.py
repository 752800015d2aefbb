#!/usr/bin/env python
"""`python scripts/make_report.py ...` in a checkout is `iris-report ...`: iris_vision/scripts/make_report.py."""

import sys

from iris_vision.scripts.make_report import main

if __name__ == "__main__":
    sys.exit(main())
