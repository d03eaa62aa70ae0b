#!/usr/bin/env python
"""The robust RLS-NAC's ablation table: `python scripts/ablation.py --help`."""

import sys

from rlsnac.cli.ablation import main

if __name__ == "__main__":
    sys.exit(main())
