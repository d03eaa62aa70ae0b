"""CLI flags built from the learners' config dataclasses (`rlsnac.learners.registry.LEARNERS`).

Each field of each learner's frozen dataclass becomes `--<field-name>`; the help
text is the docstring written under the field, read from the source (Python
keeps no attribute docstrings at run time). A field shared by several learners
(alpha, bound) is one flag that applies to each of them.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import textwrap

from rlsnac.cli._args import Parser, finite_float, nonneg_int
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


def add_learner_flags(p: Parser) -> None:
    """One argument group per learner, each field a flag (default None = the config's)."""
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
            owners = flags[f.name]
            shown = ", ".join(
                f"{a} {getattr(LEARNERS[a].config(), f.name)}" for a in owners
            ) if len(owners) > 1 else str(getattr(defaults, f.name))  # fmt: skip
            group.add_argument(
                "--" + f.name.replace("_", "-"),
                dest=f.name,
                type=_parse_type(getattr(defaults, f.name)),
                help=f"{docs.get(f.name, f.name)} ({shown})".replace("%", "%%"),
            )
