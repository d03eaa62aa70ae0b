"""Command-line entry points (the top layer): one module per command, each with a
`main(argv=None) -> int`, the target of its console script (`rlsnac-train` ->
`rlsnac.cli.train:main`, pyproject.toml) and of `python -m rlsnac.cli.<command>`;
`scripts/*.py` only call these.

Usage errors print one line on stderr (`<prog>: error: <what is wrong>`) and exit with
status 2, before anything is written. The library below never imports this package;
where it rejects user input it raises `rlsnac.core.errors.UsageError`, which the commands
print.

This file imports nothing: `python -m rlsnac.cli.train` runs the module as `__main__`, and a
copy this package had already imported would make runpy warn and run the other one.
"""
