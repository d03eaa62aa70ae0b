"""Command-line entry points (the top layer); `scripts/*.py` only call these.

One module per command. Usage errors print one line on stderr
(`<prog>: error: <what is wrong>`) and exit with status 2, before anything is
written. The library below never imports this package; where it rejects user
input it raises `rlsnac.core.errors.UsageError`, which the commands print.
"""

from rlsnac.cli.compare import compare_main
from rlsnac.cli.fig1 import fig1_main
from rlsnac.cli.limit import limit_main
from rlsnac.cli.render import render_main
from rlsnac.cli.sweep import sweep_main
from rlsnac.cli.train import train_main
from rlsnac.core.errors import UsageError

__all__ = [
    "UsageError",
    "compare_main",
    "fig1_main",
    "limit_main",
    "render_main",
    "sweep_main",
    "train_main",
]
