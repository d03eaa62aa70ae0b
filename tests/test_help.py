"""Every command's --help: each flag's help text whole (no sentence cut off), the learner
flags' the whole first paragraph of their field's docstring."""

import argparse
import ast
import dataclasses
import inspect
import re
import textwrap

import pytest

import rlsnac.cli as cli
from rlsnac.cli._fields import hyper_flags
from rlsnac.learners.registry import LEARNERS

MAINS = [name for name in cli.__all__ if name.endswith("_main")]
#: A help text cut mid-sentence ends so (before its "(default)" part): the cuts seen were
#: "... over", "... takes the", "... a positive", "... >= 0;".
CUT = re.compile(r"([,;:(]|\b(a|an|the|of|over|to|and|or|its|in|by|with|for|on))$")


def _parsers(main_name: str, monkeypatch) -> list[argparse.ArgumentParser]:
    """The parser(s) `main(["--help"])` prints, caught as it prints."""
    seen = []

    def catch(self, file=None):
        seen.append(self)
        raise SystemExit(0)

    monkeypatch.setattr(argparse.ArgumentParser, "print_help", catch)
    with pytest.raises(SystemExit):
        getattr(cli, main_name)(["--help"])
    return seen


def _without_default(text: str) -> str:
    text = text.strip()
    while text.endswith(")") and "(" in text:  # a trailing "(default ...)" part
        depth, i = 0, len(text) - 1
        for i in range(len(text) - 1, -1, -1):
            depth += {")": 1, "(": -1}.get(text[i], 0)
            if depth == 0:
                break
        if i == 0:
            break
        text = text[:i].rstrip()
    return text


@pytest.mark.parametrize("main", MAINS)
def test_no_help_text_is_cut_mid_sentence(main, monkeypatch):
    (parser,) = _parsers(main, monkeypatch)
    texts = [a.help for a in parser._actions if a.help and a.help != argparse.SUPPRESS]
    assert texts
    cut = [t for t in texts if CUT.search(_without_default(t % {}))]  # argparse's % escapes
    assert not cut, cut


def _raw_docs(cls) -> dict[str, str]:
    docs = {}
    for c in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(c):
            continue
        body = ast.parse(textwrap.dedent(inspect.getsource(c))).body[0].body
        for node, nxt in zip(body, body[1:], strict=False):
            if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr):
                if isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str):
                    docs[node.target.id] = nxt.value.value
    return docs


def test_learner_flags_show_the_fields_whole_first_paragraph(monkeypatch):
    (parser,) = _parsers("train_main", monkeypatch)
    helps = {a.dest: a.help % {} for a in parser._actions if a.help}
    owners = hyper_flags()  # a shared field's flag shows its first learner's docstring
    checked = 0
    for algo, entry in LEARNERS.items():
        for name, doc in _raw_docs(entry.config).items():
            paragraph = " ".join(doc.strip().split("\n\n")[0].split())
            if name in helps and owners[name][0] == algo:
                assert helps[name].startswith(paragraph), (name, helps[name])
                checked += 1
    assert checked > 30
