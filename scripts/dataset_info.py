#!/usr/bin/env python
"""`python scripts/dataset_info.py ...` in a checkout is `iris-dataset-info ...`: iris_vision/scripts/dataset_info.py."""

import sys

from iris_vision.scripts.dataset_info import main

if __name__ == "__main__":
    sys.exit(main())
