"""The documentation's cross-references: citations of the design and links to headings.

The project's design is ``docs/design.md``; the code and the documents cite its sections as
``docs/design.md §N`` (in ``docs/*.md`` prose also as a link ``design.md#<anchor>``). These tests
read every file of the repository (``git ls-files``: tracked files and untracked ones git does
not ignore) and check that

* every citation of the design uses that form (the name of the file as it is in the repository),
* every cited section N is a heading ``## N. ...`` of ``docs/design.md``,
* every link to a heading of a document under ``docs/`` (``docs/results.md#...`` anywhere, a
  Markdown link ``[text](file.md#anchor)`` or ``[text](#anchor)`` in a document) points at a
  heading that exists, with GitHub's anchors.
"""

from __future__ import annotations

import json
import re
import subprocess
import unicodedata
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DESIGN_FILE = ROOT / "docs" / "design.md"
SELF = Path(__file__).resolve()

#: An old citation: the design's name in capitals and without its folder, with or without
#: ``.md``, before a section sign (or the file name alone). The class ``[N]`` keeps this file
#: from matching itself.
OLD_FORM = re.compile(r"\bDESIG[N](?:\.md\b|\s*§)")
#: A citation in the settled form, with the sections it names: ``§3``, ``§3, §5``, ``§2 and §4``,
#: ``§6-§7``, ``§3-5``.
CITATION = re.compile(r"docs/design\.md\s*(§\s*\d+(?:\s*(?:,|and|or|-|–|to)\s*§?\s*\d+)*)")
SECTION_NUMBER = re.compile(r"(-|–|to)?\s*§?\s*(\d+)")
#: ``docs/<name>.md#anchor`` written anywhere (a docstring, a comment, a link).
DOCS_ANCHOR = re.compile(r"(?<![\w./-])(?:\.\./)?docs/([\w./-]+?\.md)#([\w-]+)")
#: A Markdown link with an anchor: ``[text](path.md#anchor)`` or ``[text](#anchor)``.
MD_LINK = re.compile(r"\]\(\s*<?([^)\s#>]*)#([^)\s>]+)>?\s*\)")
#: A Markdown link to a heading of the design whose text names a section: ``[design §4](design.md#...)``.
DESIGN_LINK = re.compile(r"\[([^\]]*?§\s*(\d+)[^\]]*)\]\(\s*<?((?:\.\./)*(?:docs/)?design\.md)#([^)\s>]+)")
TEXT_SUFFIXES = {".py", ".md", ".ipynb", ".yaml", ".yml", ".toml", ".txt", ".cfg", ".ini", ".sh",
                 ".in", ".tex", ".csv", ".json", ""}


def repository_files() -> list[Path]:
    """The files of the checkout: tracked, and untracked ones that git does not ignore."""
    try:
        out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as e:  # not a git checkout
        pytest.skip(f"git ls-files failed: {e}")
    files = []
    for name in out.split("\0"):
        path = ROOT / name
        if name and path.suffix in TEXT_SUFFIXES and path.is_file() and path.resolve() != SELF:
            files.append(path)
    return files


def text_lines(path: Path) -> list[tuple[str, str]]:
    """``(location, line)`` for each line of a text file; a notebook's lines are its cells'
    source lines (``file:cell 3:2``). Binary and non-UTF-8 files give nothing."""
    try:
        text = path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError):
        return []
    rel = path.relative_to(ROOT).as_posix()
    if path.suffix == ".ipynb":
        try:
            cells = json.loads(text)["cells"]
        except (ValueError, KeyError, TypeError):
            return [(f"{rel}:{i}", line) for i, line in enumerate(text.splitlines(), 1)]
        out = []
        for c, cell in enumerate(cells, 1):
            source = cell.get("source", "")
            source = "".join(source) if isinstance(source, list) else source
            out += [(f"{rel}:cell {c}:{i}", line) for i, line in enumerate(source.splitlines(), 1)]
        return out
    return [(f"{rel}:{i}", line) for i, line in enumerate(text.splitlines(), 1)]


@cache
def all_lines() -> tuple[tuple[Path, str, str], ...]:
    return tuple((path, loc, line) for path in repository_files() for loc, line in text_lines(path))


def github_anchor(heading: str) -> str:
    """GitHub's anchor of a heading's text: inline markup dropped, lower case, every character
    but letters, marks, digits, ``_``, ``-`` and spaces removed, spaces made hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)   # links and images: their text
    text = re.sub(r"<[^>]+>", "", text).replace("`", "")      # HTML tags, code spans
    text = re.sub(r"(\*+|(?<!\w)_+|_+(?!\w))", "", text)       # emphasis
    keep = (c for c in text.strip().lower()
            if c in " -" or unicodedata.category(c)[0] in "LMN" or unicodedata.category(c) == "Pc")
    return "".join(keep).replace(" ", "-")


@cache
def headings(path: Path) -> tuple[tuple[int, str, str], ...]:
    """``(level, text, anchor)`` of a Markdown file's headings (outside fenced code), in order;
    a repeated anchor gets ``-1``, ``-2``, ... as on GitHub."""
    seen: dict[str, int] = {}
    out = []
    fence = None
    for line in path.read_text(encoding="utf-8").splitlines():
        stripped = line.lstrip()
        if stripped.startswith(("```", "~~~")):
            mark = stripped[:3]
            fence = None if fence == mark else (fence or mark)
            continue
        m = re.match(r" {0,3}(#{1,6})\s+(.*?)\s*#*\s*$", line)
        if fence is None and m:
            base = github_anchor(m.group(2))
            n = seen.get(base, 0)
            out.append((len(m.group(1)), m.group(2), base if n == 0 else f"{base}-{n}"))
            seen[base] = n + 1
    return tuple(out)


def anchors(path: Path) -> frozenset[str]:
    return frozenset(anchor for _, _, anchor in headings(path))


def design_sections() -> dict[int, str]:
    """Section number -> anchor, from the ``## N. Title`` headings of ``docs/design.md``."""
    out = {}
    for level, text, anchor in headings(DESIGN_FILE):
        m = re.match(r"(\d+)\. \S", text)
        if level == 2 and m:
            out[int(m.group(1))] = anchor
    return out


def design_anchor_sections() -> dict[str, int]:
    """Anchor of every heading of ``docs/design.md`` -> the numbered section it lies in."""
    out, section = {}, 0
    for level, text, anchor in headings(DESIGN_FILE):
        m = re.match(r"(\d+)\. \S", text)
        if level == 2:
            section = int(m.group(1)) if m else 0
        if section:
            out[anchor] = section
    return out


def cited_sections(citation: str) -> list[int]:
    """``§3, §5`` -> [3, 5]; ``§6-§8`` -> [6, 7, 8]."""
    out: list[int] = []
    for m in SECTION_NUMBER.finditer(citation):
        n = int(m.group(2))
        if m.group(1) and out:
            out += list(range(out[-1] + 1, n + 1))
        else:
            out.append(n)
    return out


def test_github_anchors():
    assert github_anchor("3. Missions: LTL over finite traces") == "3-missions-ltl-over-finite-traces"
    assert github_anchor("10. Module map: who may import whom") == "10-module-map-who-may-import-whom"
    assert github_anchor('Table I — one detector per case (paper §IV-B, "Performance Metrics")') == (
        "table-i--one-detector-per-case-paper-iv-b-performance-metrics")
    assert github_anchor("The LTLf-learning benchmark families (`benchmarks/bench_families.py`)") == (
        "the-ltlf-learning-benchmark-families-benchmarksbench_familiespy")
    assert github_anchor("Outputs: where `nwn` writes") == "outputs-where-nwn-writes"
    assert cited_sections("§3") == [3]
    assert cited_sections("§2 and §4") == [2, 4]
    assert cited_sections("§6-§8") == [6, 7, 8]
    assert cited_sections("§3, §5") == [3, 5]


def test_the_design_has_its_sections_in_order():
    sections = design_sections()   # numbered 1..n, none skipped (they are never renumbered)
    assert list(sections) == list(range(1, 12)), sections


def test_the_checks_see_old_and_new_citations():
    old = "DESIG" + "N.md §3"
    assert OLD_FORM.search(old) and OLD_FORM.search(old.replace(".md", ""))
    assert not OLD_FORM.search("docs/design.md §3")
    assert [m.group(1) for m in CITATION.finditer("(docs/design.md §2 and §4).")] == ["§2 and §4"]
    assert [m.groups() for m in DOCS_ANCHOR.finditer("see docs/results.md#a-b.")] == [
        ("results.md", "a-b")]
    assert [m.groups() for m in MD_LINK.finditer("[x](design.md#4-nets) [y](#z)")] == [
        ("design.md", "4-nets"), ("", "z")]
    link = DESIGN_LINK.search("([design §4, “Dead ends”](design.md#dead-ends))")
    assert link and (link.group(2), link.group(4)) == ("4", "dead-ends")
    assert design_anchor_sections()["dead-ends"] == 4


def test_the_design_is_cited_by_its_path_in_the_repository():
    """The design's old name (capitals, no folder) names no file of a clone: it is docs/design.md."""
    bad = [f"{loc}: {line.strip()}" for _, loc, line in all_lines() if OLD_FORM.search(line)]
    assert not bad, (f"{len(bad)} citations of the design in an old form (write docs/design.md §N):\n"
                     + "\n".join(bad))


def test_every_cited_section_of_the_design_exists():
    sections = design_sections()
    bad = []
    for _, loc, line in all_lines():
        for m in CITATION.finditer(line):
            missing = [n for n in cited_sections(m.group(1)) if n not in sections]
            if missing:
                bad.append(f"{loc}: §{missing} not in docs/design.md: {line.strip()}")
    assert not bad, "\n".join(bad)


def test_links_to_headings_of_the_docs_exist():
    bad = []
    for path, loc, line in all_lines():
        targets = {(ROOT / "docs" / m.group(1), m.group(2)) for m in DOCS_ANCHOR.finditer(line)}
        if path.suffix in (".md", ".ipynb"):
            for m in MD_LINK.finditer(line):
                target = (path.parent / m.group(1)).resolve() if m.group(1) else path
                if target.suffix == ".md" and (target.parent == ROOT / "docs" or target == path):
                    targets.add((target, m.group(2)))
        for target, anchor in sorted(targets):
            rel = target.relative_to(ROOT).as_posix() if target.is_relative_to(ROOT) else target
            if not target.is_file():
                bad.append(f"{loc}: {rel} does not exist")
            elif anchor not in anchors(target):
                bad.append(f"{loc}: {rel} has no heading #{anchor}")
    assert not bad, "\n".join(bad)



def test_a_link_to_a_section_of_the_design_names_that_section():
    """``[design §3](design.md#4-nets-within-nets)`` would send the reader to the wrong section."""
    sections = design_anchor_sections()
    bad = []
    for _, loc, line in all_lines():
        for m in DESIGN_LINK.finditer(line):
            if sections.get(m.group(4)) not in (None, int(m.group(2))):
                bad.append(f"{loc}: the text says §{m.group(2)}, the anchor #{m.group(4)} is in "
                           f"§{sections[m.group(4)]}: {line.strip()}")
    assert not bad, "\n".join(bad)
