#!/usr/bin/env python
"""Speed table of simulators, learners and renderer: `python scripts/benchmark.py --help`."""

import sys

from rlsnac.cli import benchmark_main

if __name__ == "__main__":
    sys.exit(benchmark_main())
