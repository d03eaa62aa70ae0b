#!/usr/bin/env python
"""The crawler's physical limit per simulator: `python scripts/limit.py --help`."""

import sys

from rlsnac.cli import limit_main

if __name__ == "__main__":
    sys.exit(limit_main())
