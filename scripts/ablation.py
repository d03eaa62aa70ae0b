#!/usr/bin/env python
"""The robust RLS-NAC's ablation table: `python scripts/ablation.py --help`."""

import sys

from rlsnac.cli.ablation import ablation_main

if __name__ == "__main__":
    sys.exit(ablation_main())
