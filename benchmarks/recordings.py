"""``orthosis estimate`` end to end: rows per second and peak memory against a plain polars read.

For 600,000 and 3,600,000 rows (the noise scenario's 1 kHz sensors repeated, the input format of
``orthosis estimate``), each measurement runs in a fresh process and reports its wall time and
peak resident memory (``ru_maxrss``): ``estimate`` (read, check, estimate, write a CSV) and a plain
``polars.read_csv`` of the same file. Writes ``bench-recordings.json`` and the section between the
markers in BENCHMARKS.md (``make bench``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- recordings: begin (benchmarks/recordings.py) -->"
END = "<!-- recordings: end -->"

_CHILD = r"""
import resource, sys, time
from pathlib import Path
kind, path, out = sys.argv[1:4]
t0 = time.perf_counter()
if kind == "estimate":
    from orthosis.cli import main
    assert main(["estimate", path, "--out", out]) == 0
else:
    import polars as pl
    df = pl.read_csv(path)
    assert df.height > 0
wall = time.perf_counter() - t0
print(wall, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
"""


def make_file(path: Path, rows: int) -> None:
    """Write ``rows`` rows of the noise scenario's sensors, repeated, with a continuing time."""
    import numpy as np

    from orthosis.io.output import BlockWriter
    from orthosis.recording import sensor_columns
    from orthosis.sim.runner import run_scenario
    from orthosis.sim.scenarios import load_scenario

    r = run_scenario(load_scenario("noise"))
    s, v = r.sensors.samples[:-1], r.sensors.valid[:-1]
    n = s.shape[0]
    with path.open("wb") as fh:
        w = BlockWriter(fh)
        for start in range(0, rows, n):
            m = min(n, rows - start)
            t = (start + np.arange(m, dtype=np.int64)) * 1000
            w.write(sensor_columns(t, s[:m], v[:m]))


def measure(kind: str, path: Path, out: Path) -> tuple[float, int]:
    """Wall time (s) and peak memory (bytes) of one measurement in a fresh process."""
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, kind, str(path), str(out)],
        capture_output=True,
        text=True,
        check=True,
        timeout=1200,
    )
    wall, rss = proc.stdout.split()[-2:]
    return float(wall), int(rss)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=int, nargs="+", default=[600_000, 3_600_000])
    p.add_argument("--out", type=Path, default=ROOT)
    args = p.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for rows in args.rows:
            path = Path(tmp) / f"rec-{rows}.csv"
            make_file(path, rows)
            size = path.stat().st_size
            entry: dict[str, object] = {"rows": rows, "file_mb": size / 1e6}
            for kind in ("estimate", "polars_read"):
                wall, rss = measure(kind, path, Path(tmp) / "est.csv")
                entry[kind] = {"s": wall, "rows_per_s": rows / wall, "peak_mb": rss / 1e6}
            results.append(entry)
            print(json.dumps(entry))
    (args.out / "bench-recordings.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = [
        BEGIN,
        "",
        "`orthosis estimate` end to end (read, check, estimate, write CSV), each in a fresh",
        "process, against a plain `polars.read_csv` of the same file (peak: ru_maxrss):",
        "",
        "| rows | file MB | estimate rows/s | estimate peak MB | polars read rows/s "
        "| read peak MB |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for e in results:
        est, rd = e["estimate"], e["polars_read"]
        assert isinstance(est, dict) and isinstance(rd, dict)
        lines.append(
            f"| {e['rows']:,} | {e['file_mb']:.0f} | {est['rows_per_s']:,.0f} | "
            f"{est['peak_mb']:.0f} | {rd['rows_per_s']:,.0f} | {rd['peak_mb']:.0f} |"
        )
    lines += ["", END]
    md = args.out / "BENCHMARKS.md"
    text = md.read_text() if md.exists() else ""
    block = "\n".join(lines)
    if BEGIN in text and END in text:
        text = text[: text.index(BEGIN)] + block + text[text.index(END) + len(END) :]
    else:
        text = text.rstrip("\n") + "\n\n## Recordings\n\n" + block + "\n"
    md.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
