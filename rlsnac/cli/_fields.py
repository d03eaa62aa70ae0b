"""CLI flags built from the learners' config dataclasses (`rlsnac.learners.registry.LEARNERS`).

Each field of a learner's frozen dataclass becomes `--<field-name>`, scoped to that
learner: `train.py --algo X` offers X's fields only, each with X's own help (the
docstring written under the field, with its range) and X's default, and refuses another
learner's flag in one line naming the flags X has. Two learners' fields of one name
(nac's `--beta`, RLS forgetting, and mbie's, an exploration bonus in cm) are two flags
that never meet.

The docstrings are read from the source (Python keeps no attribute docstrings at run
time) by the ~30 lines below rather than by tyro or jsonargparse, which do the same
(`pip install --dry-run`: tyro 1.0.17 brings docstring_parser and typeguard;
jsonargparse 4.54.0 nothing): both bring their own parser, and with it their own help
layout, error messages and exit paths, where every command here keeps argparse's flags,
the one-line errors of `rlsnac.cli.arguments.Parser` (exit 2), presets and --resume (which
need to know which flags were given) and the `--algo NAME` interface; tyro would also
make the learner a subcommand. What they would replace is this reader alone.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import textwrap

from rlsnac.cli.arguments import Parser, finite_float, nonneg_int
from rlsnac.learners.registry import LEARNERS


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """{field name: the first paragraph of the docstring under it} of a dataclass, inherited
    fields included (a subclass's docstring for a field wins)."""
    docs = {}
    for c in reversed(cls.__mro__):
        if dataclasses.is_dataclass(c):
            docs.update(_own_field_docs(c))
    return docs


def _own_field_docs(cls: type) -> dict[str, str]:
    """field_docs of the fields written in `cls`'s own body."""
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body
    docs = {}
    for node, nxt in zip(body, body[1:], strict=False):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[node.target.id] = first_paragraph(nxt.value.value)
    return docs


def first_paragraph(doc: str) -> str:
    """The docstring's first paragraph, whole, on one line (its lines joined): the help of
    the field's flag (its first line alone cut many mid-sentence)."""
    return " ".join(textwrap.dedent(doc).strip().split("\n\n")[0].split())


def hyper_flags() -> dict[str, list[str]]:
    """{field name: the algos whose config has it}, in registry then field order."""
    flags: dict[str, list[str]] = {}
    for algo, entry in LEARNERS.items():
        for f in dataclasses.fields(entry.config):
            flags.setdefault(f.name, []).append(algo)
    return flags


def _parse_type(default: object):
    if isinstance(default, bool):
        raise TypeError("bool learner fields need an explicit flag")
    return nonneg_int if isinstance(default, int) else finite_float


def learner_fields(algo: str) -> list[str]:
    """The fields of `algo`'s config that are flags (`hyper_flags`), in the config's order."""
    flags = hyper_flags()
    return [f.name for f in LEARNERS[algo].fields() if algo in flags.get(f.name, ())]


def flag(name: str) -> str:
    """The flag of field `name`: --<name with dashes>."""
    return "--" + name.replace("_", "-")


def foreign_flag(argv: list[str], algo: str) -> str | None:
    """The first learner flag in `argv` that `algo` does not have (another learner's), as a
    one-line refusal naming it, its learners and `algo`'s flags; None if there is none."""
    own = set(learner_fields(algo))
    owners = hyper_flags()
    for token in argv:
        if token == "--":
            break
        name = token[2:].split("=", 1)[0].replace("-", "_") if token.startswith("--") else ""
        if name in owners and name not in own:
            has = ", ".join(flag(f) for f in learner_fields(algo)) or "none"
            return (f"{flag(name)} applies to --algo {'/'.join(owners[name])}, not {algo}; "
                    f"--algo {algo}'s flags: {has}")  # fmt: skip
    return None


def add_learner_flags(p: Parser, algo: str | None = None) -> None:
    """`algo`'s fields as flags, in one argument group, each with `algo`'s own help, range
    and default (default None = the config's). `algo` None: every learner's fields (a field
    of several learners is one flag, listed under the first; only --resume parses so, to
    refuse them all)."""
    if algo is not None:
        entry = LEARNERS[algo]
        docs, defaults = field_docs(entry.config), entry.config()
        group = p.add_argument_group(f"{entry.label} (--algo {algo})")
        for name in learner_fields(algo):
            value = getattr(defaults, name)
            group.add_argument(
                flag(name), dest=name, type=_parse_type(value),
                help=f"{docs.get(name, name)} ({value})".replace("%", "%%"),
            )  # fmt: skip
        return
    flags = hyper_flags()
    for algo, entry in LEARNERS.items():
        group = None
        docs = field_docs(entry.config)
        defaults = entry.config()
        for f in dataclasses.fields(entry.config):
            if flags[f.name][0] != algo:
                continue  # a shared field is listed under the first learner that has it
            if group is None:
                group = p.add_argument_group(f"{entry.label} (--algo {algo})")
            group.add_argument(
                flag(f.name), dest=f.name, type=_parse_type(getattr(defaults, f.name)),
                help=f"{docs.get(f.name, f.name)} ({getattr(defaults, f.name)})".replace("%", "%%"),
            )  # fmt: skip
