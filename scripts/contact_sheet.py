#!/usr/bin/env python
"""`python scripts/contact_sheet.py ...` in a checkout is `iris-contact-sheet ...`: iris_vision/scripts/contact_sheet.py."""

import sys

from iris_vision.scripts.contact_sheet import main

if __name__ == "__main__":
    sys.exit(main())
