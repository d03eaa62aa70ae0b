#!/usr/bin/env python
"""Record the crawler's gait to .mp4/.gif: `python scripts/render.py --help`."""

import sys

from rlsnac.cli.render import main

if __name__ == "__main__":
    sys.exit(main())
