"""Measured figures of the hazard table (docs/safety.md), on the rig in lockstep.

Usage::

    python tools/safety_figures.py            # print the figures as a markdown table
    python tools/safety_figures.py --json     # the same as JSON
    python tools/safety_figures.py --write    # regenerate the section of docs/safety.md
    python tools/safety_figures.py --check    # exit 1 if docs/safety.md is stale

The measurements are :mod:`hil.safety` (the rig runs from a checkout); this script runs them.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from hil.safety import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
