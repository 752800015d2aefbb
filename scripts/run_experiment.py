#!/usr/bin/env python
"""`python scripts/run_experiment.py ...` in a checkout is `iris-experiment ...`: iris_vision/scripts/run_experiment.py."""

import sys

from iris_vision.scripts.run_experiment import main

if __name__ == "__main__":
    sys.exit(main())
