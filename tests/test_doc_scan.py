"""No measurement typed by hand in the docs: a scan of README.md and docs/*.md.

A measurement drifts when the data change; `scripts/docs.py` keeps only what sits inside
its markers in step with the data. So a measurement-like number in the prose of a page
must sit inside a marker, `<!-- n: PATH#FORMAT -->..<!-- /n -->` or a
`<!-- generated: NAME ... -->` .. `<!-- /generated -->` block (tools/docs/numbers.py),
or it goes. Exempt pages: the history (`docs/history.md`, `docs/history-*.md`: dated,
superseded measurements, kept as they were) and files starting with `_`.

Not scanned (removed before the scan): the markers' contents, HTML comments, code blocks
(fenced, or indented by 4 spaces outside a list), inline code (`...`), link targets
(`](...)`), bare URLs and `doi:` identifiers.

**Measurement-like** (flagged), in the remaining prose:

* a decimal number: `1.588`, `0.04`, `-0.3`, `1.5k`, `3e-4`;
* a number with thousands separators, `1,096`, `20,000`, or an integer of four digits or
  more that is not a year (1900–2099) nor a citation's (`LNAI 3801`): `1469`, `100000`;
* a number with a unit of time, size, speed, length or mass: `134 s`, `5 min`, `2 h`, `40 ms`,
  `12 MB` (B, KB, kB, MB, GB, KiB, MiB, GiB), `34 cm`, `3 mm`, `12 m`, `1 kg`, `1,100 steps/s`,
  `it/s`, `fps`; with or without a space;
* a percentage: `91 %`, `91%`;
* a ratio: `7×`, `3x` (a multiplier, not a product like `10 × 20`).

**Not measurement-like** (not flagged):

* a plain integer under 1000 without a unit: counts of trials or pages, years (`2005`), dates
  (`2026-12-24`: integers between hyphens), equation, section, figure and table numbers,
  the paper's page numbers (`pp. 65–72`), citations (`[8]`, `LNAI 3801`);
* `20k`, `100k`: a budget of steps, as the comparison's tables name their checkpoints
  (a setting; `1.5k`, a decimal, is flagged);
* a version: `3.2.1` (two dots or more), `v1.2`, or a decimal after a software name, with
  or without a version sign (`Python ≥ 3.11`, `MuJoCo 3.2`, `torch==2.13`);
* a section or equation number: `§3.2`, `Sec. 3.2`, `eq. (4.1)`;
* part of a name: a number glued to a letter or `_` (`nac-lam0.9`, `v0`, `fig1_mujoco`);
* a setting, not a measurement: a decimal after a Greek parameter symbol (`λ = 0.9`,
  `α 0.0003`: the paper's parameters and the learners' variants) or after a `--flag`
  (`--watch-delay 0.05`, a parameter of a command);
* degrees (`12°`, the robot's joint ranges from the paper's specification).

The allow-list `ALLOW` is (page, exact text, reason): an offender is allowed when it lies
inside an occurrence of that text on its line (page `*`: on any scanned page). Each entry
must still be needed (a test fails on one that no longer matches a page that exists).

Run as a script, it prints the offenders of the given pages (default: all scanned pages)
as `page:line: text  | the line`, and a count per page:

    python tests/test_doc_scan.py [FILES]
"""

from __future__ import annotations

import bisect
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: (page, exact text, reason): the whole allow-list. Keep it small; a reason each.
ALLOW: list[tuple[str, str, str]] = [
    (
        "*",
        "90 % of the limit",
        "the threshold of the comparison's 'steps to 90 %' (rlsnac.experiments.comparison"
        ".TARGET, its tables' own heading), a definition on every page that uses it",
    ),
    ("*", "steps to 90 %", "the same threshold, as the tables' column is named"),
    (
        "docs/robot.md",
        "upper arm 34 cm, forearm 20 cm",
        "the robot's specification (Kimura's, the paper's reference [8]), a definition of"
        " the model and not a measurement; the models' tests check their links against it",
    ),
    (
        "docs/robot.md",
        "shoulder at (32, 18) cm",
        "the robot's specification, as above",
    ),
    (
        "docs/robot.md",
        "over the first 0.3 s of each 0.4 s control step",
        "the paper's servo timing, the models' definition (rlsnac.core.robot.CONTROL_STEP_S,"
        " tested against dm_control's control timestep)",
    ),
]

#: The pages the scan reads: README.md and docs/*.md, but not the history or `_` files.
EXEMPT = re.compile(r"(^|/)_[^/]*$|^docs/history(-[^/]*)?\.md$")

_UNIT = (
    r"(?:(?:trial-)?steps/s|it/s|fps|ms|µs|us|ns|s|sec|seconds?|min|minutes?|h|hours?|"
    r"[KkMGT]i?B|B|bytes|cm|mm|km|m|kg)"
)
#: A number (sign, thousands, decimals), not glued to a word or a dot before it.
NUMBER = re.compile(
    r"(?<![\w.,])(?P<sign>[-−+]?)(?P<num>\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d+(?:\.\d+)?"
    r"(?:[eE][-+]?\d+)?)"
    r"(?P<tail>\.\d)?"
)
UNIT_AFTER = re.compile(rf"[ \u00a0\u202f]?(?P<unit>{_UNIT}|%|×|x)(?![\w/])")
K_AFTER = re.compile(r"k(?!\w)")
VERSION_BEFORE = re.compile(
    r"(?:\b(?:python|mujoco|dm[-_]control|gymnasium|gym|sb3|stable-baselines3|torch|pytorch|"
    r"numpy|numba|ray|ruff|torchrl|shimmy|cleanrl|rl[- ]zoo3?|pip|chromium|mesa|rliable|"
    r"pytest|setuptools|version|release|v)\s*(?:[≥>=<~!]=?|==)?\s*|\bv)$",
    re.I,
)
SECTION_BEFORE = re.compile(
    r"(?:§|\bsec(?:tion)?\.?|\beq(?:uation)?s?\.?|\bfig(?:ure)?\.?)\s*\(?$", re.I
)
CITATION_BEFORE = re.compile(r"(?:\b(?:LNAI|LNCS|vol|no|pp?)\.?|\bISBN|\bISSN)\s*$", re.I)
SETTING_BEFORE = re.compile(r"(?:[λαβγδεηκμνρστωΛ]\w*\s*(?:=|≈|:)?\s*|--[\w-]+[ =])$")

_BLOCK = re.compile(r"<!-- generated: .+? -->\n.*?<!-- /generated -->", re.S)
_INLINE = re.compile(r"<!-- n: .+? -->.*?<!-- /n -->", re.S)
_COMMENT = re.compile(r"<!--.*?-->", re.S)
_FENCE = re.compile(r"^[ \t]*(```|~~~).*?^[ \t]*\1[^\n]*$", re.S | re.M)
_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)
_LINK_TARGET = re.compile(r"\]\([^)\s]*(?:\s+\"[^\"]*\")?\)")
_URL = re.compile(r"<?https?://[^\s>)]+>?|\bdoi:\S+", re.I)


@dataclass(frozen=True)
class Offender:
    page: str
    line: int
    text: str  # the number as written, with its unit
    context: str  # the page's line

    def __str__(self) -> str:
        return f"{self.page}:{self.line}: {self.text}"


def _blank(m: re.Match) -> str:
    """The match's text as spaces, its newlines kept (so line numbers and columns hold)."""
    return re.sub(r"[^\n]", " ", m[0])


_LIST_ITEM = re.compile(r"^\s*(?:[*+-]|\d+[.)])\s")


def _blank_indented_code(text: str) -> str:
    """`text` with its indented code blocks blanked: lines indented by 4 spaces or a tab
    after a blank line, outside a list (where such lines continue the item)."""
    lines = text.split("\n")
    in_code = False
    context = ""  # the last non-blank line outside a code block
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        indented = line.startswith(("    ", "\t"))
        after_blank = i > 0 and not lines[i - 1].strip()
        if indented and (in_code or (after_blank and not _in_list(context))):
            in_code = True
            lines[i] = " " * len(line)
            continue
        in_code = False
        context = line
    return "\n".join(lines)


def _in_list(line: str) -> bool:
    return bool(_LIST_ITEM.match(line) or line.startswith((" ", "\t")))


def prose(text: str) -> str:
    """`text` with everything the scan does not read blanked out, positions kept."""
    for pattern in (_BLOCK, _INLINE, _COMMENT, _FENCE):
        text = pattern.sub(_blank, text)
    text = _blank_indented_code(text)
    for pattern in (_CODE, _LINK_TARGET, _URL):
        text = pattern.sub(_blank, text)
    return text


def measurements(text: str) -> list[tuple[int, int]]:
    """The (start, end) spans of the measurement-like numbers of `text` (prose)."""
    out = []
    for m in NUMBER.finditer(text):
        if m["tail"]:
            continue  # a version: 3.2.1
        before = text[max(0, m.start() - 40) : m.start()]
        after = text[m.end() : m.end() + 20]
        num = m["num"]
        unit = UNIT_AFTER.match(after)
        if unit and unit["unit"] in ("×", "x") and re.match(r"[ \u00a0\u202f]?[×x][ ]?\d", after):
            unit = None  # a product, 10 × 20: not a ratio
        decimal = "." in num or "e" in num.lower()
        k = decimal and K_AFTER.match(after)
        if re.match(r"[^\W\d]", after) and not (unit or k):
            continue  # part of a name (11596448_9), or a word glued to it
        if after.startswith("°"):
            continue  # degrees: the robot's joint ranges and moves
        if SECTION_BEFORE.search(before) or SETTING_BEFORE.search(before):
            continue
        if decimal and VERSION_BEFORE.search(before):
            continue
        big = not decimal and "," not in num and len(num) >= 4
        if big and (1900 <= int(num) <= 2099 or CITATION_BEFORE.search(before)):
            big = False  # a year, or a citation's volume or page
        if decimal or "," in num or unit or big:
            end = m.end() + (unit.end() if unit else 1 if k else 0)
            out.append((m.start() - len(m["sign"]), end))
    return out


def _allowed(page: str, line: str, span: tuple[int, int], used: set[int] | None) -> bool:
    """Whether the (column) span of `line` lies inside an allow-list text of `page`."""
    for i, (p, text, _reason) in enumerate(ALLOW):
        if p not in (page, "*"):
            continue
        for m in re.finditer(re.escape(text), line):
            if m.start() <= span[0] and span[1] <= m.end():
                if used is not None:
                    used.add(i)
                return True
    return False


def scan_text(text: str, page: str, used: set[int] | None = None) -> list[Offender]:
    """The offenders of one page's text (`page`: its path from the repository root)."""
    out = []
    shown = text.splitlines()
    read = prose(text)
    starts = [0] + [i + 1 for i, c in enumerate(read) if c == "\n"]
    for a, b in measurements(read):
        n = bisect.bisect_right(starts, a)  # 1-based line number
        col = (a - starts[n - 1], b - starts[n - 1])
        if not _allowed(page, shown[n - 1], col, used):
            out.append(Offender(page, n, read[a:b].strip(), shown[n - 1]))
    return out


def _name(path: Path, root: Path = ROOT) -> str:
    path = path.resolve()
    try:
        return path.relative_to(root).as_posix()
    except ValueError:
        return path.as_posix()


def scanned_pages(root: Path = ROOT) -> list[Path]:
    """README.md and docs/*.md, without the exempt pages."""
    pages = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    return [p for p in pages if p.is_file() and not EXEMPT.search(_name(p, root))]


def scan_page(path: Path, used: set[int] | None = None) -> list[Offender]:
    return scan_text(path.read_text(encoding="utf-8"), _name(path), used)


# --- the tests --------------------------------------------------------------------------


def _page_ids() -> list[str]:
    return [_name(p) for p in scanned_pages()]


def test_the_pages_are_found():
    """The scan reads README.md and the docs, and not the history."""
    names = _page_ids()
    assert "README.md" in names and any(n.startswith("docs/") for n in names)
    assert "docs/history.md" not in names and not any("/_" in n for n in names)


@pytest.mark.parametrize("page", _page_ids())
def test_no_measurement_typed_by_hand(page):
    """Each measurement-like number of the page sits inside a generator's marker."""
    offenders = scan_page(ROOT / page)
    if offenders:
        lines = "\n".join(f"{o}  | {o.context.strip()}" for o in offenders)
        pytest.fail(f"{len(offenders)} hand-typed measurement(s):\n{lines}", pytrace=False)


PLANTED = """\
# A page

The crawler reaches 1.588 cm per step, in <!-- n: timings/x#t -->134 s<!-- /n -->;
the limit is <!-- n: limits/mujoco/limit#f3 -->1.911<!-- /n -->.

<!-- generated: fig1-results -->
| learner | kinematic |
| --- | --- |
| RLS-NAC | 0.354 ± 0.135 |
<!-- /generated -->

```bash
python scripts/train.py --watch-delay 0.05 --steps 12,000
```

    python scripts/train.py --steps 20,000

Run `--watch-delay 0.05`; RLS-NAC with λ = 0.9 as in the paper (2005, pp. 65–72, eq. 3.2),
MuJoCo 3.2.1 on Python ≥
3.11, `nac-lam0.9`, nac-lam0.9, 20k steps, 10 trials, 12°, 3 × 800 MB, 10 × 20 cells,
[a link](renders/compare_0.5.md), doi:10.1007/11596448_9, 2026-12-24, LNAI 3801.
* A list item

    continues here after 1.5 s, at trial 1469.

It took 5 min and 1,096 steps/s, used 12 MB, 91 % of the limit, 7× faster, and -0.25.
A loss of 3e-4 with α = 3e-4.
"""


def test_planted_decimals_are_flagged_and_markers_are_not():
    """A typed decimal, timing, size, thousands, percentage, ratio and negative number are
    flagged with their line; the same numbers inside markers, code, a link target, a
    setting, a version, a name or a citation are not."""
    found = [(o.line, o.text) for o in scan_text(PLANTED, "docs/planted.md")]
    assert found == [
        (3, "1.588 cm"),
        (20, "800 MB"),
        (24, "1.5 s"),
        (24, "1469"),
        (26, "5 min"),
        (26, "1,096 steps/s"),
        (26, "12 MB"),
        (26, "91 %"),
        (26, "7×"),
        (26, "-0.25"),
        (27, "3e-4"),
    ]
    # the marker's own text, typed outside it, is flagged
    assert [o.text for o in scan_text("It is 1.911 here.\n", "docs/x.md")] == ["1.911"]
    assert scan_text("It is <!-- n: limits/mujoco/limit#f3 -->1.911<!-- /n --> here.\n", "x") == []


def test_the_allow_list_allows_only_its_text_on_its_page():
    """An allow-list entry allows its exact text on its page only; the same number
    elsewhere on the line, or on another page, is flagged; a `*` entry holds on any page."""
    page, text = "docs/robot.md", "upper arm 34 cm, forearm 20 cm"
    assert (page, text) in [(p, t) for p, t, _ in ALLOW]
    line = f"The spec: {text}; measured 34 cm.\n"
    assert [o.text for o in scan_text(line, page)] == ["34 cm"]
    assert [o.text for o in scan_text(line, "docs/other.md")] == ["34 cm", "20 cm", "34 cm"]
    line = "The steps to 90 % of the limit; 90 % of trials.\n"
    assert [o.text for o in scan_text(line, "docs/any.md")] == ["90 %"]


def test_every_allow_list_entry_is_needed():
    """An entry whose page exists allows something on it (a stale entry goes)."""
    used: set[int] = set()
    for p in scanned_pages():
        scan_page(p, used)
    stale = [
        (page, text)
        for i, (page, text, _) in enumerate(ALLOW)
        if (page == "*" or (ROOT / page).is_file()) and i not in used
    ]
    assert not stale, f"allow-list entries matching nothing: {stale}"


def main(argv: list[str]) -> int:
    """Print the offenders of the pages in `argv` (default: every scanned page)."""
    paths = [Path(a) for a in argv] or scanned_pages()
    total = 0
    counts = []
    for path in paths:
        offenders = scan_page(path)
        for o in offenders:
            print(f"{o}  | {o.context.strip()}")
        counts.append((_name(path), len(offenders)))
        total += len(offenders)
    print()
    for name, n in counts:
        print(f"{n:5d}  {name}")
    print(f"{total:5d}  total")
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
