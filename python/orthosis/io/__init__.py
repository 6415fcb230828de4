"""Recordings in and estimates out: CSV, OpenSim ``.mot``/``.sto``, C3D and CAN logs.

The readers turn a file into blocks of named columns (:mod:`orthosis.io.sources`); one pipeline
(:mod:`orthosis.io.stream`) maps the file's column names onto ours, converts units and insole
forms, places every row on the sample grid (the rate from the data), fills lost samples, resamples
slower streams, checks the values against their physical ranges and runs the estimators block by
block, so memory does not grow with the recording's length. ``orthosis estimate`` and
:func:`orthosis.recording.read_recording` are built on it; :mod:`orthosis.io.canlog` estimates a
CAN log through the node's own core instead.
"""

from __future__ import annotations

__all__: list[str] = []
