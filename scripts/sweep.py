#!/usr/bin/env python
"""Final velocity over a grid of learner hyperparameters: `python scripts/sweep.py --help`."""

import sys

from rlsnac.cli.sweep import main

if __name__ == "__main__":
    sys.exit(main())
