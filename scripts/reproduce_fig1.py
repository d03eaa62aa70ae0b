#!/usr/bin/env python
"""Park, Kim & Kang (2005) Fig. 1, RLS-NAC and SGA: `python scripts/reproduce_fig1.py --help`."""

import sys

from rlsnac.cli.fig1 import main

if __name__ == "__main__":
    sys.exit(main())
