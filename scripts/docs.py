#!/usr/bin/env python
"""The docs' numbers from the committed data: `python scripts/docs.py [--check]`."""

import sys

from rlsnac.cli import docs_main

if __name__ == "__main__":
    sys.exit(docs_main())
