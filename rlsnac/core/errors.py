"""Error types shared by every layer (the lowest layer: imports nothing of rlsnac).

The library raises `UsageError` where a value that came from the user (a flag, a
config field, a run directory) is not allowed; `rlsnac.cli` turns it into the
one-line `<prog>: error: ...` message and exit status 2. The library never
imports the CLI: this module is where the two meet.
"""

from __future__ import annotations


class UsageError(ValueError):
    """A bad command line, config value or run directory; the CLI exits with status 2.

    A subclass of ValueError, so code that validates with ValueError (the config
    dataclasses) and code that catches it keep working unchanged.
    """
