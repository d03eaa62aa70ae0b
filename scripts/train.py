#!/usr/bin/env python
"""Train RLS-NAC or SGA on the crawler: `python scripts/train.py --help`."""

import sys

from rlsnac.cli import train_main

if __name__ == "__main__":
    sys.exit(train_main())
