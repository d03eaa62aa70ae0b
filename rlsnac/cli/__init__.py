"""Command-line entry points (the top layer): one module per command, each with a
`main(argv=None) -> int`, the target of its console script (`rlsnac-train` ->
`rlsnac.cli.train:main`, pyproject.toml) and of `python -m rlsnac.cli.<command>`;
`scripts/*.py` only call these.

Usage errors print one line on stderr (`<prog>: error: <what is wrong>`) and exit with
status 2, before anything is written. The library below never imports this package;
where it rejects user input it raises `rlsnac.core.errors.UsageError`, which the commands
print.

Nothing is imported here eagerly: `python -m rlsnac.cli.train` runs the module as
`__main__`, and a copy already imported by this package would make runpy warn and run
the other one. The `<command>_main` names resolve on first use (`__getattr__`).
"""

from __future__ import annotations

import importlib

#: name -> the module of `rlsnac.cli` that defines it.
_LAZY = {
    "ablation_main": "rlsnac.cli.ablation",
    "compare_main": "rlsnac.cli.compare",
    "fig1_main": "rlsnac.cli.fig1",
    "limit_main": "rlsnac.cli.limit",
    "render_main": "rlsnac.cli.render",
    "sweep_main": "rlsnac.cli.sweep",
    "train_main": "rlsnac.cli.train",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_LAZY[name]), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
