#!/usr/bin/env python
"""`python scripts/render_images.py ...` in a checkout is `iris-render ...`: iris_vision/scripts/render_images.py."""

import sys

from iris_vision.scripts.render_images import main

if __name__ == "__main__":
    sys.exit(main())
