"""``orthosis estimate`` end to end: rows per second and peak memory against a plain polars read.

For 600,000 and 3,600,000 rows (the noise scenario's 1 kHz sensors repeated, the input format of
``orthosis estimate``), each measurement runs in a fresh process and reports its wall time (from
before ``import orthosis.cli``, so the imports count; and of the run alone), its CPU time and its
peak resident memory (``VmHWM``: ``ru_maxrss`` would also count the RSS of this forking parent):
``estimate`` (read, check, estimate, write a CSV) and a plain ``polars.read_csv`` of the same file.
Each is repeated (``--repeat``) after one warm-up run that is not counted (bytecode cached as an
installed package has it, the file in the page cache: :func:`child_env`): the median and the
spread are reported, the machine being shared.
Writes ``bench-recordings.json`` and the section between the markers in BENCHMARKS.md
(``make bench``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- recordings: begin (benchmarks/recordings.py) -->"
END = "<!-- recordings: end -->"

_CHILD = r"""
import os, resource, sys, time
from pathlib import Path
kind, path, out = sys.argv[1:4]
t0 = time.perf_counter()
if kind == "estimate":
    from orthosis.cli import main
    t1 = time.perf_counter()
    with open(os.devnull, "w") as null:
        sys.stdout = null
        assert main(["estimate", path, "--out", out]) == 0
        sys.stdout = sys.__stdout__
else:
    import polars as pl
    t1 = time.perf_counter()
    df = pl.read_csv(path)
    assert df.height > 0
t2 = time.perf_counter()
r = resource.getrusage(resource.RUSAGE_SELF)
hwm = next(ln for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
print(t2 - t0, t2 - t1, r.ru_utime + r.ru_stime, int(hwm.split()[1]) * 1024)
"""


def make_file(path: Path, rows: int) -> None:
    """Write ``rows`` rows of the noise scenario's sensors, repeated, with a continuing time.

    Every other copy runs backwards in time (sitting down again), so the angles are continuous: a
    copy joined to the next (standing to seated in one sample) is refused as not one recording.
    """
    import numpy as np

    from orthosis.io.output import BlockWriter
    from orthosis.recording import sensor_columns
    from orthosis.sim.runner import run_scenario
    from orthosis.sim.scenarios import load_scenario

    r = run_scenario(load_scenario("noise"))
    s, v = r.sensors.samples[:-1], r.sensors.valid[:-1]
    s, v = np.concatenate([s, s[::-1]]), np.concatenate([v, v[::-1]])
    n = s.shape[0]
    with path.open("wb") as fh:
        w = BlockWriter(fh)
        for start in range(0, rows, n):
            m = min(n, rows - start)
            t = (start + np.arange(m, dtype=np.int64)) * 1000
            w.write(sensor_columns(t, s[:m], v[:m]))


def child_env(tmp: Path) -> dict[str, str]:
    """Return the measured processes' environment: bytecode cached as an installed package has it.

    ``pip install`` compiles a package's modules; an editable install (``make dev``) and a
    ``PYTHONDONTWRITEBYTECODE`` environment would make every measured run compile them anew. The
    children write and read their bytecode under ``tmp`` (``PYTHONPYCACHEPREFIX``), filled by a
    warm-up run that is not measured (it also brings the file into the page cache).
    """
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
    return env


def measure(
    kind: str, path: Path, out: Path, env: dict[str, str] | None = None
) -> tuple[float, float, float, int]:
    """Wall time with and without the imports, CPU s, peak memory (bytes): one fresh process."""
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, kind, str(path), str(out)],
        capture_output=True,
        text=True,
        check=True,
        timeout=1200,
        env=env,
    )
    wall, run, cpu, rss = proc.stdout.split()[-4:]
    return float(wall), float(run), float(cpu), int(rss)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rows", type=int, nargs="+", default=[600_000, 3_600_000])
    p.add_argument("--out", type=Path, default=ROOT)
    p.add_argument("--repeat", type=int, default=3, help="measurements of each (median, spread)")
    args = p.parse_args(argv)
    results = []
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        env = child_env(Path(tmp))
        for rows in args.rows:
            path = Path(tmp) / f"rec-{rows}.csv"
            make_file(path, rows)
            size = path.stat().st_size
            entry: dict[str, object] = {"rows": rows, "file_mb": size / 1e6}
            for kind in ("estimate", "polars_read"):
                measure(kind, path, Path(tmp) / "est.csv", env)  # warm-up, not counted
                runs = [measure(kind, path, Path(tmp) / "est.csv", env) for _ in range(args.repeat)]
                walls = sorted(r[0] for r in runs)
                entry[kind] = {
                    "s": statistics.median(walls),
                    "rows_per_s": rows / statistics.median(walls),
                    "rows_per_s_min": rows / walls[-1],
                    "rows_per_s_max": rows / walls[0],
                    "rows_per_s_without_imports": rows / statistics.median(r[1] for r in runs),
                    "cpu_s": statistics.median(r[2] for r in runs),
                    "peak_mb": max(r[3] for r in runs) / 1e6,
                }
            results.append(entry)
            print(json.dumps(entry))
    (args.out / "bench-recordings.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = [
        BEGIN,
        "",
        "`orthosis estimate` end to end (read, check, estimate, write CSV), each in a fresh",
        "process after one uncounted warm-up (bytecode cached as an installed package has it),",
        "against a plain `polars.read_csv` of the same file: rows/s from before the imports",
        f"(median of {args.repeat} runs, min-max), without the imports, CPU seconds (user + sys,",
        f"on {os.cpu_count()} cores), peak resident memory (VmHWM); load average before the runs",
        f"{load_before:.2f}:",
        "",
        "| rows | file MB | estimate rows/s (min-max) | without imports | CPU s | peak MB "
        "| polars read rows/s (min-max) | without imports | CPU s | read peak MB |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for e in results:
        cells = [f"{e['rows']:,}", f"{e['file_mb']:.0f}"]
        for kind in ("estimate", "polars_read"):
            m = e[kind]
            assert isinstance(m, dict)
            cells += [
                f"{m['rows_per_s']:,.0f} ({m['rows_per_s_min']:,.0f}-{m['rows_per_s_max']:,.0f})",
                f"{m['rows_per_s_without_imports']:,.0f}",
                f"{m['cpu_s']:.2f}",
                f"{m['peak_mb']:.0f}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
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
