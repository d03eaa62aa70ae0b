"""Every command's --help: each flag's help text whole (no sentence cut off), the learner
flags' the whole first paragraph of their field's docstring."""

import argparse
import ast
import dataclasses
import importlib
import inspect
import pkgutil
import re
import textwrap

import pytest

import rlsnac.cli as cli
from rlsnac.cli._fields import hyper_flags
from rlsnac.cli.train import train_main
from rlsnac.learners.registry import LEARNERS

#: Every command, as "module:function": a module `rlsnac.cli.<name>` with a `main` (its
#: console script's) calls `<name>_main`; the tools' commands (scripts/docs.py, ...) too.
MAINS = [
    f"rlsnac.cli.{m.name}:{m.name}_main"
    for m in pkgutil.iter_modules(cli.__path__)
    if hasattr(importlib.import_module(f"rlsnac.cli.{m.name}"), "main")
] + [
    "tools.docs.cli:docs_main",
    "tools.benchmark.cli:benchmark_main",
    "tools.time_readme:time_readme_main",
    "tools.limit.cli:limit_main",
    "tools.compare_timings:compare_main",
]


def _id(main: str) -> str:
    module, name = main.split(":")
    return name if module.startswith("rlsnac.") else f"{module}:{name}"


#: A help text cut mid-sentence ends so (before its "(default)" part): the cuts seen were
#: "... over", "... takes the", "... a positive", "... >= 0;".
CUT = re.compile(r"([,;:(]|\b(a|an|the|of|over|to|and|or|its|in|by|with|for|on))$")


def _parsers(main_name: str, monkeypatch, *argv: str) -> list[argparse.ArgumentParser]:
    """The parser(s) `main([*argv, "--help"])` prints, caught as it prints."""
    seen = []

    def catch(self, file=None):
        seen.append(self)
        raise SystemExit(0)

    monkeypatch.setattr(argparse.ArgumentParser, "print_help", catch)
    with pytest.raises(SystemExit):
        module, name = main_name.split(":")
        getattr(importlib.import_module(module), name)([*argv, "--help"])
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


@pytest.mark.parametrize("main", MAINS, ids=_id)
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


@pytest.mark.parametrize("algo", list(LEARNERS))
def test_learner_flags_show_the_fields_whole_first_paragraph(algo, monkeypatch):
    """`--algo X --help` lists X's fields, each with X's own docstring (its first paragraph,
    whole) and X's default, and no other learner's flag."""
    (parser,) = _parsers("rlsnac.cli.train:train_main", monkeypatch, "--algo", algo)
    helps = {a.dest: a.help % {} for a in parser._actions if a.help}
    docs = _raw_docs(LEARNERS[algo].config)
    defaults = LEARNERS[algo].config()
    for f in dataclasses.fields(LEARNERS[algo].config):
        paragraph = " ".join(docs[f.name].strip().split("\n\n")[0].split())
        assert helps[f.name] == f"{paragraph} ({getattr(defaults, f.name)})", f.name
    others = set(hyper_flags()) - {f.name for f in dataclasses.fields(LEARNERS[algo].config)}
    assert others and not others & set(helps)


def test_a_shared_flag_name_has_each_learners_own_help(monkeypatch, capsys):
    """--beta is RLS-NAC's forgetting factor in (0, 1] and MBIE-EB's exploration bonus in
    cm: each learner's --help says its own."""
    for algo, beta in [("nac", "RLS forgetting factor, in (0, 1]; 1 = no forgetting. (0.99)"),
                       ("mbie", "MBIE-EB bonus beta / sqrt(n(c, a)) on a tried pair's reward, "
                                "cm; >= 0 (0: none). (0.5)")]:  # fmt: skip
        (parser,) = _parsers("rlsnac.cli.train:train_main", monkeypatch, "--algo", algo)
        assert {a.dest: a.help for a in parser._actions}["beta"] == beta
    monkeypatch.undo()  # print the help for real
    with pytest.raises(SystemExit):
        train_main(["--algo", "mbie", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--beta BETA MBIE-EB bonus" in text and "forgetting" not in text
    assert "--shoulder-deg" in text and "--lam" not in text


def test_a_flag_of_another_learner_is_refused_in_one_line(tmp_path, capsys):
    """--lam with --algo mbie: exit 2 before anything is written, one line naming the flag,
    the learners it belongs to and mbie's own flags."""
    out = tmp_path / "run"
    assert train_main(["--algo", "mbie", "--lam", "0.9", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    mbie = ", ".join("--" + f.name.replace("_", "-") for f in LEARNERS["mbie"].fields())
    assert err == (f"train.py: error: --lam applies to --algo nac/nac-robust, not mbie; "
                   f"--algo mbie's flags: {mbie}\n")  # fmt: skip
    assert not out.exists()
    # the preset's learner scopes the flags too; --flag=value is seen as well
    assert train_main(["--preset", "paper", "--trace=0.5", "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        "train.py: error: --trace applies to --algo sga, not nac; --algo nac's flags: "
        "--alpha, --beta, --gamma, --lam, --delta, --bound\n"
    )
    assert not out.exists()
