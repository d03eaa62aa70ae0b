#!/usr/bin/env python
"""The README's two commands, timed in a clean clone with a new venv:
`python scripts/time_readme.py demo test [--repeat N] [--write-timings]`."""

import sys

from rlsnac.cli.readme_commands import readme_commands_main

if __name__ == "__main__":
    sys.exit(readme_commands_main())
