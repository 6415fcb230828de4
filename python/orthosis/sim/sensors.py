"""Sensors as a real orthosis has them: joint encoders and a two-cell insole.

From the simulated truth (:class:`orthosis.sim.plant.PlantRecord`) the sensor model produces, per
sample, the ankle encoder reading ``phi1``, the knee encoder reading ``kappa = phi1 - phi2`` (knee
flexion), and the insole's toe and heel normal and shear forces, signed, in N (DESIGN.md section 3).

The order of operations is the paper's (section 5.1 and DESIGN.md section 6): white noise is added
to ``q = [phi1, phi2]``, to the ground reaction ``F_x``, ``F_z`` and to ``s_CoP``; the shear may be
suppressed (``F_x = 0``); an offset (step or ramp) may be added to ``s_CoP`` (the foot moving in the
shoe); then the encoder readings are derived from the noisy ``q`` and the insole readings from the
noisy ``(F_x, F_z, s_CoP)`` by the core's :meth:`orthosis._core.FootParams.split` (eqs. 21-23, shear
shared in proportion to the normal forces). Optional quantization rounds the readings to an LSB, and
an optional lower insole rate samples the insole every ``1 / insole_rate_hz`` and holds the value
(sample-and-hold), as a 100 Hz insole on a 1 kHz bus does.

The noise is drawn from :class:`numpy.random.Generator`, five standard normals per sample in the
order ``phi1, phi2, F_x, F_z, s_CoP``, always (scaled by zero where a sigma is zero), so a seed
gives the same noise whatever the other settings are. :class:`SensorStream` is the model one cycle
at a time (for a plant node); :func:`measure` runs it over a whole record, with identical results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orthosis._core import FootParams
from orthosis.errors import ConfigError, check_finite_fields
from orthosis.sim.plant import PROGRESS_EVERY, PlantRecord, Progress


@dataclass(frozen=True)
class SensorSettings:
    """What the sensors add to the truth.

    Attributes
    ----------
    angle_noise_rad : float
        Standard deviation of the white noise on each of ``phi1`` and ``phi2``, rad.
    force_noise_n : float
        Standard deviation of the white noise on each of ``F_x`` and ``F_z``, N.
    cop_noise_m : float
        Standard deviation of the white noise on ``s_CoP``, m.
    shear : bool
        False suppresses the shear: ``F_x = 0`` (no noise either), both shear readings zero.
    cop_offset_m : float
        Offset added to ``s_CoP`` (positive toward the toe), m; reached at ``cop_offset_time_s +
        cop_ramp_s``.
    cop_offset_time_s : float
        Onset of the offset, s.
    cop_ramp_s : float
        0 for a step; otherwise the offset rises linearly over this time, s.
    angle_quantum_rad : float
        Encoder LSB in rad (0: no quantization).
    force_quantum_n : float
        Insole LSB in N (0: no quantization).
    insole_rate_hz : float
        Insole sample rate in Hz; below the 1 kHz bus rate each value is held until the next one
        (must divide the bus rate).
    knee_axis_offset_m : list of float
        A structural error of the estimators' model (the honest limits of
        :mod:`orthosis.calibration`): the orthosis's knee hinge sits this far from the anatomical
        knee, ``[along the shank toward the hip, normal to it toward the front]`` in m, and its
        thigh bar reaches the thigh at a cuff ``thigh_cuff_m`` above the knee; the knee encoder
        reads the angle between the shank and that bar, not the knee's flexion. ``[0, 0]``: the
        hinge is on the knee's axis.
    thigh_cuff_m : float
        Distance of the orthosis's thigh cuff from the anatomical knee along the thigh, m.
    foot_roll_radius_m : float
        A structural error of the estimators' model (a foot that is not fixed at the ankle): the
        ankle moves over the sole as the shank rotates, by this radius times the change of
        ``phi1`` since the first sample, so the insole's centre of pressure relative to the ankle
        is off by that much (m). 0: the foot is fixed.
    """

    angle_noise_rad: float = 0.0
    force_noise_n: float = 0.0
    cop_noise_m: float = 0.0
    shear: bool = True
    cop_offset_m: float = 0.0
    cop_offset_time_s: float = 1.0
    cop_ramp_s: float = 0.0
    angle_quantum_rad: float = 0.0
    force_quantum_n: float = 0.0
    insole_rate_hz: float = 1000.0
    knee_axis_offset_m: tuple[float, float] | list[float] = (0.0, 0.0)
    thigh_cuff_m: float = 0.2
    foot_roll_radius_m: float = 0.0

    def __post_init__(self) -> None:
        check_finite_fields(
            "sensors",
            self,
            (
                "angle_noise_rad",
                "force_noise_n",
                "cop_noise_m",
                "cop_ramp_s",
                "angle_quantum_rad",
                "force_quantum_n",
            ),
            zero_ok=True,
        )
        for name in ("cop_offset_m", "cop_offset_time_s"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"sensors.{name} must be finite")
        if not (math.isfinite(self.insole_rate_hz) and self.insole_rate_hz > 0.0):
            raise ConfigError(f"sensors.insole_rate_hz must be > 0, got {self.insole_rate_hz}")
        offset = tuple(self.knee_axis_offset_m)
        if len(offset) != 2 or not all(math.isfinite(v) for v in offset):
            raise ConfigError(f"sensors.knee_axis_offset_m must be 2 finite numbers, got {offset}")
        if not (math.isfinite(self.thigh_cuff_m) and self.thigh_cuff_m > 0.0):
            raise ConfigError(f"sensors.thigh_cuff_m must be > 0, got {self.thigh_cuff_m}")
        if not math.isfinite(self.foot_roll_radius_m):
            raise ConfigError("sensors.foot_roll_radius_m must be finite")

    def hinge_thigh_angle(self, phi1: float, phi2: float) -> float:
        """Compute the thigh angle the knee encoder sees through an offset hinge, rad.

        Parameters
        ----------
        phi1, phi2 : float
            True shank and thigh angles, rad.

        Returns
        -------
        float
            Angle of the orthosis's thigh bar (hinge to cuff) from the horizontal, rad; `phi2`
            when the hinge is on the knee's axis.
        """
        along, normal = self.knee_axis_offset_m
        if along == 0.0 and normal == 0.0:
            return phi2
        # hinge = knee + along u1 + normal n1 (u1 along the shank, n1 its normal toward -x, the
        # front); cuff = knee + thigh_cuff u2
        c1, s1 = math.cos(phi1), math.sin(phi1)
        dx = self.thigh_cuff_m * math.cos(phi2) - along * c1 + normal * s1
        dz = self.thigh_cuff_m * math.sin(phi2) - along * s1 - normal * c1
        return math.atan2(dz, dx)

    def cop_offset(self, time_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Compute the offset added to ``s_CoP`` at each instant, m.

        Parameters
        ----------
        time_s : ndarray
            Sample instants in s.

        Returns
        -------
        ndarray
            Offset in m, same shape as `time_s`.
        """
        if self.cop_offset_m == 0.0:
            return np.zeros_like(time_s)
        if self.cop_ramp_s == 0.0:
            return np.where(time_s >= self.cop_offset_time_s, self.cop_offset_m, 0.0)
        frac = np.clip((time_s - self.cop_offset_time_s) / self.cop_ramp_s, 0.0, 1.0)
        return self.cop_offset_m * frac


@dataclass(frozen=True)
class SensorRecord:
    """The sensor readings, one row per sample, plus the noisy intermediate signals.

    Attributes
    ----------
    time_us : ndarray of int64
        Sample instants in microseconds, ``(N,)``.
    samples : ndarray
        ``(N, 6)`` readings in the core's column order ``[ankle_angle, knee_flexion, toe_normal,
        heel_normal, toe_shear, heel_shear]`` (rad, rad, N, N, N, N).
    valid : ndarray of bool
        ``(N, 3)`` validity ``[ankle, knee, insole]`` (all True in the simulator).
    q : ndarray
        Noisy ``[phi1, phi2]`` the encoder readings were derived from, rad, ``(N, 2)``.
    ground_force_n : ndarray
        Noisy (and possibly shear-suppressed) ``[F_x, F_z]``, N, ``(N, 2)``.
    cop_m : ndarray
        Noisy and offset ``s_CoP``, m, ``(N,)``.
    """

    time_us: NDArray[np.int64]
    samples: NDArray[np.float64]
    valid: NDArray[np.bool_]
    q: NDArray[np.float64]
    ground_force_n: NDArray[np.float64]
    cop_m: NDArray[np.float64]


def _quantize(x: float, lsb: float) -> float:
    if lsb == 0.0:
        return x
    return float(np.round(x / lsb)) * lsb


@dataclass(frozen=True)
class SensorReading:
    """One cycle's readings and the noisy values they were derived from.

    Attributes
    ----------
    sample : tuple of float
        ``(ankle_angle, knee_flexion, toe_normal, heel_normal, toe_shear, heel_shear)`` in rad, rad,
        N, N, N, N: the core's sample order.
    q : tuple of float
        Noisy ``(phi1, phi2)``, rad.
    ground_force_n : tuple of float
        Noisy (possibly shear-suppressed) ``(F_x, F_z)``, N.
    cop_m : float
        Noisy and offset ``s_CoP``, m.
    """

    sample: tuple[float, float, float, float, float, float]
    q: tuple[float, float]
    ground_force_n: tuple[float, float]
    cop_m: float


class SensorStream:
    """The sensor model one cycle at a time (what a plant node sends each millisecond).

    Each call to :meth:`read` draws five standard normals (``phi1``, ``phi2``, ``F_x``, ``F_z``,
    ``s_CoP``) from the generator, whatever the settings, so a seed gives the same noise sequence in
    every configuration, and :func:`measure` (which uses this class) gives the same readings as a
    stream fed with the same truth.

    Parameters
    ----------
    settings : SensorSettings
        Noise, shear suppression, CoP offset, quantization, insole rate.
    foot : orthosis.FootParams
        The true insole geometry.
    rng : numpy.random.Generator
        Source of the noise.
    dt_s : float
        Sample period of the stream, s; the insole rate must divide ``1 / dt_s``.
    """

    def __init__(
        self, settings: SensorSettings, foot: FootParams, rng: np.random.Generator, dt_s: float
    ) -> None:
        self.settings = settings
        self.foot = foot
        self.rng = rng
        bus_rate_hz = 1.0 / dt_s
        ratio = bus_rate_hz / settings.insole_rate_hz
        self.hold = round(ratio)
        if self.hold < 1 or abs(self.hold - ratio) > 1e-9:
            raise ConfigError(
                f"sensors.insole_rate_hz={settings.insole_rate_hz} must divide the sample rate "
                f"{bus_rate_hz:g} Hz"
            )
        self._count = 0
        self._insole = (0.0, 0.0, 0.0, 0.0)
        self._phi1_start: float | None = None

    def read(
        self, time_us: int, q: ArrayLike, ground_force_n: ArrayLike, cop_m: float
    ) -> SensorReading:
        """Read the sensors at one sample instant.

        Parameters
        ----------
        time_us : int
            Sample instant, microseconds (for the CoP offset).
        q : array_like
            True ``[phi1, phi2]``, rad.
        ground_force_n : array_like
            True ground reaction ``[F_x, F_z]``, N.
        cop_m : float
            True centre of pressure, m.

        Returns
        -------
        SensorReading
            The readings.
        """
        s = self.settings
        e = self.rng.standard_normal(5)
        q_true = np.asarray(q, dtype=np.float64)
        f_true = np.asarray(ground_force_n, dtype=np.float64)
        phi1 = float(q_true[0] + s.angle_noise_rad * e[0])
        phi2 = float(
            s.hinge_thigh_angle(float(q_true[0]), float(q_true[1])) + s.angle_noise_rad * e[1]
        )
        fx = float(f_true[0] + s.force_noise_n * e[2]) if s.shear else 0.0
        fz = float(f_true[1] + s.force_noise_n * e[3])
        offset = float(s.cop_offset(np.array([time_us * 1e-6]))[0])
        if s.foot_roll_radius_m != 0.0:
            if self._phi1_start is None:
                self._phi1_start = float(q_true[0])
            offset += s.foot_roll_radius_m * (float(q_true[0]) - self._phi1_start)
        cop = float(cop_m + s.cop_noise_m * e[4] + offset)
        if self._count % self.hold == 0:
            split = self.foot.split(fx, fz, cop)
            self._insole = (
                _quantize(split[0], s.force_quantum_n),
                _quantize(split[1], s.force_quantum_n),
                _quantize(split[2], s.force_quantum_n),
                _quantize(split[3], s.force_quantum_n),
            )
        self._count += 1
        ankle = _quantize(phi1, s.angle_quantum_rad)
        knee = _quantize(phi1 - phi2, s.angle_quantum_rad)
        return SensorReading(
            sample=(ankle, knee, *self._insole),
            q=(phi1, phi2),
            ground_force_n=(fx, fz),
            cop_m=cop,
        )


def measure(
    truth: PlantRecord,
    settings: SensorSettings,
    foot: FootParams,
    rng: np.random.Generator,
    progress: Progress | None = None,
) -> SensorRecord:
    """Produce the encoder and insole readings of a simulated run.

    Parameters
    ----------
    truth : PlantRecord
        The simulated truth.
    settings : SensorSettings
        Noise, shear suppression, CoP offset, quantization, insole rate.
    foot : orthosis.FootParams
        The true insole geometry (where the toe and heel cells really are).
    rng : numpy.random.Generator
        Source of the noise: five standard normals per sample (see :class:`SensorStream`).
    progress : callable, optional
        Called as ``progress(done, total)`` (samples) every
        :data:`~orthosis.sim.plant.PROGRESS_EVERY` samples and at the end.

    Returns
    -------
    SensorRecord
        The readings, identical to a :class:`SensorStream` fed sample by sample.
    """
    stream = SensorStream(settings, foot, rng, truth.dt_s)
    n = truth.time_us.shape[0]
    # Written in place, row by row (a list of per-sample readings took several times the memory).
    samples = np.empty((n, 6), dtype=np.float64)
    q = np.empty((n, 2), dtype=np.float64)
    ground = np.empty((n, 2), dtype=np.float64)
    cop = np.empty(n, dtype=np.float64)
    for k in range(n):
        r = stream.read(
            int(truth.time_us[k]), truth.q[k], truth.ground_force_n[k], float(truth.cop_m[k])
        )
        samples[k] = r.sample
        q[k] = r.q
        ground[k] = r.ground_force_n
        cop[k] = r.cop_m
        if progress is not None and ((k + 1) % PROGRESS_EVERY == 0 or k + 1 == n):
            progress(k + 1, n)
    return SensorRecord(
        time_us=truth.time_us.copy(),
        samples=samples,
        valid=np.ones((n, 3), dtype=bool),
        q=q,
        ground_force_n=ground,
        cop_m=cop,
    )
