"""The docs' shape: at most 10 pages beside the README, none over 20,000 characters, each
in the README's reading order (history linked, outside it), each opening with what it is
for."""

import re

from _helpers import ROOT

PAGES = sorted(p for p in (ROOT / "docs").glob("*.md") if not p.name.startswith("_"))
MAX_PAGES, MAX_CHARS = 10, 20_000


def _reading_order() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Reading order", 1)[1].split("\n## ", 1)[0]
    table = [line for line in section.splitlines() if re.match(r"\| \d+ \|", line)]
    return [re.search(r"\]\((docs/[^)#]+)\)", line).group(1) for line in table]


def test_at_most_ten_pages_none_over_twenty_thousand_characters():
    assert 0 < len(PAGES) <= MAX_PAGES, [p.name for p in PAGES]
    long = {p.name: n for p in PAGES if (n := len(p.read_text())) > MAX_CHARS}
    assert not long, long


def test_every_page_is_in_the_reading_order_and_history_outside_it():
    order = _reading_order()
    assert order[0] == "docs/tutorial.md", order
    assert len(order) == len(set(order))
    assert sorted(order + ["docs/history.md"]) == sorted(f"docs/{p.name}" for p in PAGES)
    readme = (ROOT / "README.md").read_text()
    assert "](docs/history.md)" in readme.split("## Reading order", 1)[1]


def test_each_page_says_first_what_it_is_for():
    for p in PAGES:
        lines = [x for x in p.read_text().splitlines() if x.strip()]
        assert lines[0].startswith("# "), p.name
        assert not lines[1].startswith(("#", "|", "```", "<!--")), (p.name, lines[1])
