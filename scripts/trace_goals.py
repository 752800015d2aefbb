#!/usr/bin/env python
"""`python scripts/trace_goals.py ...` in a checkout is `iris-trace-goals ...`: iris_vision/scripts/trace_goals.py."""

import sys

from iris_vision.scripts.trace_goals import main

if __name__ == "__main__":
    sys.exit(main())
