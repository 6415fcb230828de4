"""Every citation of the design note names a section (or erratum) that docs/design.md has.

The code, the README and the docstrings cite the design note as "docs/design.md section N" (and,
until those citations are rewritten, as "DESIGN.md section N"). This test reads every file git
tracks, finds each such citation and fails when docs/design.md has no heading for the cited
section, so a renumbered or removed section cannot leave a dangling reference behind.

Recognised forms (the file name in any case, with or without ``docs/``):

- ``design.md section 3a``, ``design.md, section 4``, ``design.md 3a``;
- ``design.md sections 1, 3a, 7 and 8``;
- ``design.md erratum 2`` (an item of section 4, a heading ``### Erratum 2: ...``).

A citation may wrap: between its words there may be line breaks and the comment markers a wrapped
line starts with (``//``, ``///``, ``//!``, ``#``, ``*``). Section ids are a number with an
optional letter (``3a``); a dotted id (``5.1``) is taken whole and, having no heading, fails.

References inside docs/design.md itself ("see section 7") are checked the same way, except those to
the paper's sections ("paper section 2.2", and any dotted number).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "docs" / "design.md"

#: What may stand between the words of a citation: spaces and line breaks, a comma, and the
#: comment markers of a wrapped line.
_GAP = r"(?:\s|,|//[/!]?|#+|\*)+"
#: A section id as cited: ``3``, ``3a``, ``5.1`` (dotted ids never exist, so they fail).
_ID = r"\d+(?:\.\d+)*[a-z]?(?![\w])"
#: A list of ids: ``1, 3a, 7 and 8``.
_LIST = rf"{_ID}(?:(?:\s*,\s*|\s+and\s+|\s+or\s+|\s*,\s*and\s+){_ID})*"
_FILE = r"(?<![\w/])(?:docs/)?design\.md"

_SECTIONS_RE = re.compile(rf"{_FILE}{_GAP}sections{_GAP}(?P<ids>{_LIST})", re.IGNORECASE)
_SECTION_RE = re.compile(rf"{_FILE}{_GAP}section{_GAP}(?P<ids>{_ID})", re.IGNORECASE)
_BARE_RE = re.compile(rf"{_FILE}{_GAP}(?P<ids>{_ID})", re.IGNORECASE)
_ERRATA_RE = re.compile(rf"{_FILE}{_GAP}errat(?:um|a){_GAP}(?P<ids>{_LIST})", re.IGNORECASE)

#: Headings of docs/design.md: ``## 3a. The per-cycle contract``, ``### Erratum 2: ...``.
_HEADING_RE = re.compile(r"^#{1,6}[ \t]+(?P<id>\d+[a-z]?)\.[ \t]", re.MULTILINE)
_ERRATUM_HEADING_RE = re.compile(r"^#{1,6}[ \t]+Erratum[ \t]+(?P<id>\d+)\b", re.MULTILINE)

#: References inside the note: ``section 7``, ``sections 3 and 3a``, ``erratum 4``; the paper's own
#: sections are ``paper section 2.2`` or dotted.
_INTERNAL_RE = re.compile(
    rf"(?P<paper>paper\s+)?\b(?P<kind>sections?|errat(?:um|a))\s+(?P<ids>{_LIST})", re.IGNORECASE
)


def _ids(text: str) -> list[str]:
    return [i.lower() for i in re.findall(_ID, text)]


def citations(text: str) -> list[tuple[str, str, int]]:
    """Find the citations of the design note in `text`.

    Parameters
    ----------
    text : str
        A file's contents.

    Returns
    -------
    list of (kind, id, line)
        ``kind`` is ``"section"`` or ``"erratum"``, ``id`` the cited id (lower case), ``line`` the
        1-based line of the file name.
    """
    found: dict[tuple[int, str, str], None] = {}
    for kind, pattern in (
        ("section", _SECTIONS_RE),
        ("section", _SECTION_RE),
        ("section", _BARE_RE),
        ("erratum", _ERRATA_RE),
    ):
        for m in pattern.finditer(text):
            for ident in _ids(m.group("ids")):
                found[(m.start(), kind, ident)] = None
    in_order = sorted(found, key=lambda k: k[0])  # stable: a list keeps its order
    return [(kind, ident, text.count("\n", 0, pos) + 1) for pos, kind, ident in in_order]


def headings(note: str) -> tuple[set[str], set[str]]:
    """Section ids and erratum numbers that `note` (docs/design.md) has headings for.

    Parameters
    ----------
    note : str
        The design note.

    Returns
    -------
    sections, errata : set of str
        ``{"1", "2", "3", "3a", ...}`` and ``{"1", ..., "7"}``.
    """
    return (
        {m.group("id").lower() for m in _HEADING_RE.finditer(note)},
        {m.group("id") for m in _ERRATUM_HEADING_RE.finditer(note)},
    )


def dangling(text: str, note: str) -> list[str]:
    """Citations in `text` that `note` has no heading for, as ``"line N: section X"``.

    Parameters
    ----------
    text : str
        A file's contents.
    note : str
        The design note.

    Returns
    -------
    list of str
        One entry per dangling citation.
    """
    sections, errata = headings(note)
    known = {"section": sections, "erratum": errata}
    return [
        f"line {line}: {kind} {ident}"
        for kind, ident, line in citations(text)
        if ident not in known[kind]
    ]


def tracked_files() -> list[Path]:
    """Return the files git tracks (the tests run from a checkout: anything else fails)."""
    if shutil.which("git") is None:
        pytest.fail("git is not installed: the citations are checked over the files git tracks")
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, check=True, capture_output=True
        ).stdout
    except subprocess.CalledProcessError:
        pytest.fail(f"{ROOT} is not a git checkout: the citations are checked over its files")
    return [ROOT / p for p in out.decode("utf-8", "surrogateescape").split("\0") if p]


def _read_text(path: Path) -> str | None:
    try:
        data = path.read_bytes()
    except (FileNotFoundError, IsADirectoryError):  # deleted in the working tree, a submodule
        return None
    if b"\0" in data:
        return None
    return data.decode("utf-8", "replace")


@pytest.fixture(scope="module")
def note() -> str:
    """Read the design note."""
    return DESIGN.read_text(encoding="utf-8")


def test_note_has_the_cited_sections(note: str) -> None:
    """The headings the code relies on exist: sections 1-9 with 3a, errata 1-7 under section 4."""
    sections, errata = headings(note)
    assert {"1", "2", "3", "3a", "4", "5", "6", "7", "8", "9"} <= sections
    assert errata == {str(n) for n in range(1, 8)}
    start = note.index("\n## 4. ")
    end = note.index("\n## 5. ")
    for m in _ERRATUM_HEADING_RE.finditer(note):
        assert start < m.start() < end, f"erratum {m.group('id')} is not under section 4"


def test_every_citation_in_the_tree_exists(note: str) -> None:
    """Each "docs/design.md section N" and "DESIGN.md section N" of a tracked file has a heading."""
    problems = []
    count = 0
    for path in tracked_files():
        text = _read_text(path)
        if text is None:
            continue
        count += len(citations(text))
        problems += [f"{path.relative_to(ROOT)} {p}" for p in dangling(text, note)]
    assert not problems, "citations of sections docs/design.md does not have:\n" + "\n".join(
        problems
    )
    # The tree cites the note some seventy times; finding none would mean the patterns broke.
    assert count >= 50, f"only {count} citations found"


def test_references_inside_the_note_exist(note: str) -> None:
    """References such as "section 7" inside docs/design.md point to its own headings."""
    sections, errata = headings(note)
    problems = []
    for m in _INTERNAL_RE.finditer(note):
        if m.group("paper"):
            continue
        kind = "erratum" if m.group("kind").lower().startswith("errat") else "section"
        for ident in _ids(m.group("ids")):
            if "." in ident:  # a section of the paper (5.1, 2.2)
                continue
            if ident not in (errata if kind == "erratum" else sections):
                line = note.count("\n", 0, m.start()) + 1
                problems.append(f"line {line}: {kind} {ident}")
    assert not problems, "docs/design.md refers to sections it does not have:\n" + "\n".join(
        problems
    )


# The scanner on made-up text. The citations are assembled from pieces so that this file itself
# holds no citation of a section that does not exist.
_OLD = "DESIGN" + ".md"
_NEW = "docs/" + "design.md"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (f"see {_NEW} section 3a.", [("section", "3a", 1)]),
        (f"({_OLD}, section 4, of the notes)", [("section", "4", 1)]),
        (f"latency ({_OLD} 3a), us", [("section", "3a", 1)]),
        (
            f"({_OLD} sections 1, 3a, 7 and 8)",
            [("section", "1", 1), ("section", "3a", 1), ("section", "7", 1), ("section", "8", 1)],
        ),
        (f"//! x ({_OLD} section\n//! 7: bus)", [("section", "7", 1)]),
        (f"# the errata of {_OLD}\n# section 4): M q''", [("section", "4", 1)]),
        (f"/// coefficient, {_OLD}\n    /// erratum 3.", [("erratum", "3", 1)]),
        (f"{_NEW} section 5.1", [("section", "5.1", 1)]),
        (f"a\nb {_NEW} erratum 2 and {_OLD} section 9", [("erratum", "2", 2), ("section", "9", 2)]),
        ("section 4 of some other notes; design.mdx section 3; mydesign.md section 2", []),
    ],
)
def test_scanner_finds_each_form(text: str, expected: list[tuple[str, str, int]]) -> None:
    assert citations(text) == expected


def test_a_bogus_citation_fails(note: str) -> None:
    """The check can fail: a section, an erratum and a dotted id the note lacks are reported."""
    bogus = (
        f"ok {_NEW} section 3a\n"
        f"bad {_OLD} section 42\n"
        f"bad {_NEW} sections 1 and 3z\n"
        f"bad {_OLD} erratum 8\n"
        f"bad {_NEW} section 5.1\n"
    )
    assert dangling(bogus, note) == [
        "line 2: section 42",
        "line 3: section 3z",
        "line 4: erratum 8",
        "line 5: section 5.1",
    ]
