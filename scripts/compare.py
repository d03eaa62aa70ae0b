#!/usr/bin/env python
"""Every learner on one simulator, a table and figures: `python scripts/compare.py --help`."""

import sys

from rlsnac.cli.compare import main

if __name__ == "__main__":
    sys.exit(main())
