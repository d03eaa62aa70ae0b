#!/usr/bin/env python
"""Train any registered learner on the crawler: `python scripts/train.py --help`."""

import sys

from rlsnac.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
