"""Write the caps paragraph of README.md and docs/design.md from orthosis.sim.limits.

The paragraph sits between ``<!-- caps:begin ... -->`` and ``<!-- caps:end -->`` in each file and
is :func:`orthosis.sim.limits.caps_markdown`, so the numbers there are the constants'
(``MAX_DURATION_S``, ``MAX_MONTE_CARLO``). ``python tools/gen_caps_doc.py`` rewrites the
sections; ``--check [FILE ...]`` exits 1, naming the stale files, while any differs
(``tests/test_bounded_work.py`` runs it).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from orthosis.sim.limits import caps_markdown

ROOT = Path(__file__).resolve().parent.parent
FILES = (ROOT / "README.md", ROOT / "docs" / "design.md")
SECTION = re.compile(r"(<!-- caps:begin[^>]*-->)(.*?)(<!-- caps:end -->)", re.S)


def render(text: str, path: Path) -> str:
    """Return `text` with its one caps section replaced by the generated paragraph."""
    found = SECTION.findall(text)
    if len(found) != 1:
        raise SystemExit(f"{path}: {len(found)} caps sections (caps:begin ... caps:end), not 1")
    return SECTION.sub(lambda m: f"{m.group(1)}\n{caps_markdown()}\n{m.group(3)}", text)


def main(argv: list[str] | None = None) -> int:
    """Rewrite (or, with ``--check``, compare) the caps sections; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail while a section is stale")
    parser.add_argument("files", nargs="*", type=Path, help="default: README.md, docs/design.md")
    args = parser.parse_args(argv)
    stale = []
    for path in args.files or FILES:
        text = path.read_text()
        new = render(text, path)
        if new != text:
            if args.check:
                stale.append(str(path))
            else:
                path.write_text(new)
                print(f"wrote {path}")
    if stale:
        names = ", ".join(stale)
        print(f"stale caps section (run python tools/gen_caps_doc.py): {names}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
