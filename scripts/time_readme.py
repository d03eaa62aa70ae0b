#!/usr/bin/env python
"""The README's two commands, timed in a clean clone with a new venv:
`python scripts/time_readme.py demo test [--repeat N] [--write-timings]`."""

import sys

from rlsnac.cli import time_readme_main

if __name__ == "__main__":
    sys.exit(time_readme_main())
