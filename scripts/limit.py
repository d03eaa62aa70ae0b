#!/usr/bin/env python
"""The crawler's physical limit per simulator: `python scripts/limit.py --help`."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the checkout's tools/

from tools.limit.cli import limit_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(limit_main())
