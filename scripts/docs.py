#!/usr/bin/env python
"""The docs' numbers from the committed data: `python scripts/docs.py [--check]`."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # the checkout's tools/

from tools.docs.cli import docs_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(docs_main())
