"""Shared fixtures of the core's tests: parameter sets and the reference sit-to-stand path.

Only things that several test files need live here; each test derives what it checks itself.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Callable

import numpy as np
import pytest

import orthosis

#: Sitting and standing poses of the paper (Table 1 "Ref.", section 2.3), rad.
SITTING_REF = np.deg2rad([100.0, 5.0])
STANDING = np.deg2rad([90.0, 90.0])
#: Duration of the rise of the quintic sit-to-stand path used by the tests, s.
RISE_TIME_S = 1.5

Path = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


def quintic_path(q_start: np.ndarray, q_end: np.ndarray, duration_s: float) -> Path:
    """Minimum-jerk (quintic) path between two poses with its exact derivatives.

    Parameters
    ----------
    q_start, q_end : ndarray, shape (2,)
        Start and end angles ``[phi1, phi2]`` (rad).
    duration_s : float
        Duration of the motion (s); before 0 the path rests at ``q_start``, after it at ``q_end``.

    Returns
    -------
    callable
        ``path(t_s) -> (q, qd, qdd)`` in rad, rad/s, rad/s^2.
    """
    delta = np.asarray(q_end, dtype=float) - np.asarray(q_start, dtype=float)

    def path(t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tau = min(max(t_s / duration_s, 0.0), 1.0)
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration_s
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration_s**2
        return q_start + delta * s, delta * ds, delta * dds

    return path


@pytest.fixture(scope="session")
def ref_body() -> orthosis.BodyParams:
    """Table 1 "Ref." body parameters."""
    return orthosis.BodyParams.reference()


@pytest.fixture(scope="session")
def mod_body() -> orthosis.BodyParams:
    """Table 1 "Mod." body parameters."""
    return orthosis.BodyParams.modified()


@pytest.fixture(scope="session")
def foot() -> orthosis.FootParams:
    """Foot and insole geometry of DESIGN.md section 6 (the defaults)."""
    return orthosis.FootParams()


@pytest.fixture(scope="session")
def sts_path() -> Path:
    """Quintic sit-to-stand from (100, 5) deg to (90, 90) deg over 1.5 s, t = 0 at the start."""
    return quintic_path(SITTING_REF, STANDING, RISE_TIME_S)


def _random_body(rng: np.random.Generator) -> orthosis.BodyParams:
    """Draw a random but physically valid body parameter set with nonzero damping.

    Masses, lengths and inertias are drawn around Table 1 (factor 0.5 ... 2); J1 is about the
    ankle, so it is built as m1 l1^2 / 4 (parallel axis) plus a positive centroidal part, which
    keeps every drawn set physically possible whatever the core validates.
    """
    m1, m2, m3 = rng.uniform(2.0, 8.0), rng.uniform(5.0, 20.0), rng.uniform(15.0, 70.0)
    l1, l2 = rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.7)
    j1 = m1 * l1**2 / 4 + rng.uniform(0.02, 0.3)
    j2 = rng.uniform(0.1, 1.0)
    d1 = rng.uniform(0.1, 5.0)
    d2 = rng.uniform(0.1, 5.0)
    phi1_0 = math.radians(rng.uniform(92.0, 110.0))
    phi2_0 = math.radians(rng.uniform(0.0, 15.0))
    return orthosis.BodyParams(
        m1=m1,
        m2=m2,
        m3=m3,
        j1=j1,
        j2=j2,
        l1=l1,
        l2=l2,
        d1=d1,
        d2=d2,
        g=rng.uniform(9.7, 9.9),
        phi1_0=phi1_0,
        phi2_0=phi2_0,
    )


@pytest.fixture(scope="session")
def random_body() -> Callable[[np.random.Generator], orthosis.BodyParams]:
    """Return the factory of random physically valid body parameter sets (``_random_body``)."""
    return _random_body


@pytest.fixture(scope="session")
def make_path() -> Callable[[np.ndarray, np.ndarray, float], Path]:
    """Return the factory of quintic paths (``quintic_path``)."""
    return quintic_path


_PEAK = r"""
import sys
from orthosis.cli import main
def hwm():
    line = next(ln for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
    return int(line.split()[1]) * 1024
base = hwm()
assert main(["estimate", sys.argv[1], "--out", sys.argv[2]]) == 0
print(base, hwm())
"""


def _estimate_memory_growth(
    tmp_path: pathlib.Path,
    make_file: Callable[[pathlib.Path, int], None],
    rows: tuple[int, ...],
) -> dict[int, int]:
    """Peak memory of ``orthosis estimate`` beyond its imports, in a fresh process per file.

    For each count, ``make_file(path, count)`` writes the recording; returns count -> bytes
    (VmHWM after the run less VmHWM after the imports).
    """
    import subprocess
    import sys

    growth = {}
    for n in rows:
        path = tmp_path / f"rec-{n}.csv"
        make_file(path, n)
        proc = subprocess.run(
            [sys.executable, "-c", _PEAK, str(path), str(tmp_path / "est.csv")],
            capture_output=True,
            text=True,
            check=True,
            timeout=600,
        )
        base, peak = (int(x) for x in proc.stdout.split()[-2:])
        growth[n] = peak - base
        path.unlink()
    print({k: f"{v / 1e6:.0f} MB" for k, v in growth.items()})
    return growth


@pytest.fixture(scope="session")
def estimate_memory_growth() -> Callable[..., dict[int, int]]:
    """Return the peak-memory probe of ``orthosis estimate`` (``_estimate_memory_growth``)."""
    return _estimate_memory_growth


@pytest.fixture(scope="session")
def noise_record(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """Return the folder of ``orthosis simulate --scenario noise --record --no-figures``.

    It holds ``noise-sensors.csv`` (the recording, with ``reference_knee_nm``) and
    ``metrics.json``; tests copy what they change.
    """
    from orthosis.cli import main

    out = tmp_path_factory.mktemp("noise-record")
    argv = ["simulate", "--scenario", "noise", "--record", "--no-figures", "--out", str(out)]
    assert main(argv) == 0
    return out
