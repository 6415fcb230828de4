"""Type stub of the native module ``orthosis._core`` (the pyo3 binding of the Rust core).

Hand-written; ``tests/test_stub.py`` checks every signature (names, kinds, defaults, annotations)
and every return type against the built module, ``python -m mypy.stubtest orthosis._core`` the
names. The configuration classes follow the core's table (``__signature__`` of each class).
Units are SI throughout, angles in radians. ``q = [phi1, phi2]`` are the absolute shank and thigh
angles from the horizontal (paper Fig. 1); the encoders give the ankle angle ``phi1`` and the knee
flexion ``kappa = phi1 - phi2``. Torques ``u = [M_A, M_K]`` in N m, ``M_K > 0`` extends the knee.
"""

import os
from inspect import Signature
from typing import Any, ClassVar, Literal, Self, TypeAlias, final

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "INPUT_RANGES",
    "WIRE_BIT_RATE_BPS",
    "WIRE_PROTOCOL_VERSION",
    "WIRE_RE_ENABLE_KEY",
    "BodyParams",
    "CycleResult",
    "E2eState",
    "Estimates",
    "Estimator",
    "EstimatorConfig",
    "FootParams",
    "Grf",
    "Model",
    "NodeConfig",
    "NodeCore",
    "Svf",
    "__version__",
    "csv_bad_field_count",
    "format_csv",
    "quiet_load_check",
    "wire_alive_counter",
    "wire_crc8",
    "wire_decode",
    "wire_e2e_crc",
    "wire_encode",
    "wire_encode_sample",
    "wire_frame_bits_nominal",
    "wire_frame_bits_worst_case",
    "wire_frame_id",
    "wire_frame_name",
    "wire_frames",
    "wire_protect",
    "write_csv",
]

__version__: str

_Seat: TypeAlias = Literal["balanced", "literal", "none", "fitted"]
_Source: TypeAlias = Literal["OBS", "GRF", "ID"]
_Mode: TypeAlias = Literal["OFF", "ASSIST", "DEGRADED", "ZERO_TORQUE"]
_State: TypeAlias = Literal["INIT", "CALIBRATING", "STANDBY", "ASSIST", "DEGRADED", "SAFE_STOP"]
_Fault: TypeAlias = Literal[
    "NONE",
    "ENCODER_TIMEOUT",
    "INSOLE_TIMEOUT",
    "ENCODER_INVALID",
    "INSOLE_INVALID",
    "IMPLAUSIBLE_INPUT",
    "NON_FINITE",
    "DIVERGENCE",
    "OVERRUN",
    "ESTOP",
    "DRIVE_TIMEOUT",
    "DRIVE_FAULT",
    "SELF_CHECK_FAILED",
    "INTERNAL",
]

@final
class BodyParams:
    """Body segment parameters (paper Table 1), validated at construction."""

    __signature__: ClassVar[Signature]  # from the core's table

    def __new__(
        cls,
        m1: float,
        m2: float,
        m3: float,
        j1: float,
        j2: float,
        l1: float,
        l2: float,
        d1: float = 0.0,
        d2: float = 0.0,
        g: float = 9.81,
        phi1_0: float = 1.7453292519943295,
        phi2_0: float = 0.08726646259971647,
    ) -> Self: ...
    @property
    def m1(self) -> float: ...
    @property
    def m2(self) -> float: ...
    @property
    def m3(self) -> float: ...
    @property
    def j1(self) -> float: ...
    @property
    def j2(self) -> float: ...
    @property
    def l1(self) -> float: ...
    @property
    def l2(self) -> float: ...
    @property
    def d1(self) -> float: ...
    @property
    def d2(self) -> float: ...
    @property
    def g(self) -> float: ...
    @property
    def phi1_0(self) -> float: ...
    @property
    def phi2_0(self) -> float: ...
    @staticmethod
    def reference() -> BodyParams: ...
    @staticmethod
    def modified() -> BodyParams: ...
    def to_dict(self) -> dict[str, float]: ...
    def replace(self, **changes: float) -> BodyParams: ...
    def __eq__(self, other: object, /) -> bool: ...


@final
class FootParams:
    """Foot and insole geometry (DESIGN.md section 6); distances positive toward the toe."""

    __signature__: ClassVar[Signature]  # from the core's table

    def __new__(
        cls,
        mass: float = 1.45,
        ankle_height: float = 0.08,
        toe: float = 0.15,
        heel: float = 0.05,
        com: float = 0.05,
    ) -> Self: ...
    @property
    def mass(self) -> float: ...
    @property
    def ankle_height(self) -> float: ...
    @property
    def toe(self) -> float: ...
    @property
    def heel(self) -> float: ...
    @property
    def com(self) -> float: ...
    def to_dict(self) -> dict[str, float]: ...
    def centre_of_pressure(self, toe_normal: float, heel_normal: float) -> float: ...
    def ankle_torque(self, shear: float, normal: float, cop: float, g: float = 9.81) -> float: ...
    def ground_reaction(
        self, ankle_force: ArrayLike, ankle_torque: float, g: float = 9.81
    ) -> tuple[float, float, float]: ...
    def split(
        self, shear: float, normal: float, cop: float
    ) -> tuple[float, float, float, float]: ...


@final
class Model:
    """The double-inverted-pendulum leg with seat forces (paper eqs. 1-20)."""

    def __new__(
        cls,
        body: BodyParams,
        seat: _Seat = "balanced",
        seat_clearance: float = 0.08,
        seat_law: tuple[float, float, float] | None = None,
    ) -> Self: ...
    @property
    def body(self) -> BodyParams: ...
    @property
    def seat(self) -> _Seat: ...
    @property
    def seat_coefficients(self) -> tuple[float, float, float]: ...
    def positions(self, q: ArrayLike) -> NDArray[np.float64]: ...
    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]: ...
    def bias(self, q: ArrayLike, qd: ArrayLike) -> NDArray[np.float64]: ...
    def torque_matrix(self) -> NDArray[np.float64]: ...
    def seat_matrix(self, q: ArrayLike) -> NDArray[np.float64]: ...
    def seat_forces(self, q: ArrayLike) -> NDArray[np.float64]: ...
    def forward(self, q: ArrayLike, qd: ArrayLike, u: ArrayLike) -> NDArray[np.float64]: ...
    def inverse(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> NDArray[np.float64]: ...
    def ankle_reaction(
        self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike
    ) -> NDArray[np.float64]: ...
    def base_parameters(self) -> NDArray[np.float64]: ...
    def regressor(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> NDArray[np.float64]: ...
    def seat_regressor(self, q: ArrayLike) -> NDArray[np.float64]: ...
    def energy(self, q: ArrayLike, qd: ArrayLike) -> float: ...

@final
class Grf:
    """The GRF estimator alone, eqs. (21)-(27)."""

    def __new__(
        cls,
        body: BodyParams,
        foot: FootParams | None = None,
        shear: bool = True,
        inertia: bool = False,
    ) -> Self: ...
    @property
    def inertia_coefficient(self) -> float: ...
    def torques(
        self,
        toe_normal: float,
        heel_normal: float,
        toe_shear: float,
        heel_shear: float,
        ankle_angle: float,
        ankle_acceleration: float = 0.0,
    ) -> tuple[float, float]: ...

@final
class Svf:
    """Third-order Butterworth state-variable filter, exact first-order-hold discretization."""

    def __new__(cls, cutoff_hz: float = 40.0, dt: float = 0.001) -> Self: ...
    def run(self, x: ArrayLike) -> NDArray[np.float64]: ...

@final
class EstimatorConfig:
    """Configuration of the estimator bundle (ID, GRF, OBS)."""

    __signature__: ClassVar[Signature]  # from the core's table

    def __new__(
        cls,
        body: BodyParams | None = None,
        foot: FootParams | None = None,
        seat: _Seat = "balanced",
        seat_law: ArrayLike | None = None,
        seat_clearance: float = 0.08,
        cutoff_hz: float = 40.0,
        dt: float = 0.001,
        process_noise: ArrayLike | None = None,
        measurement_noise: ArrayLike | None = None,
        grf_shear: bool = True,
        grf_inertia: bool = False,
        model_shear: bool = False,
        model_shear_cutoff_hz: float = 15.0,
        seat_calibration: bool = False,
        calibration_samples: int = 50,
    ) -> Self: ...
    @property
    def body(self) -> BodyParams: ...
    @property
    def foot(self) -> FootParams: ...
    @property
    def seat(self) -> _Seat: ...
    @property
    def seat_law(self) -> NDArray[np.float64]: ...
    @property
    def seat_clearance(self) -> float: ...
    @property
    def cutoff_hz(self) -> float: ...
    @property
    def dt(self) -> float: ...
    @property
    def process_noise(self) -> NDArray[np.float64]: ...
    @property
    def measurement_noise(self) -> NDArray[np.float64]: ...
    @property
    def grf_shear(self) -> bool: ...
    @property
    def grf_inertia(self) -> bool: ...
    @property
    def model_shear(self) -> bool: ...
    @property
    def model_shear_cutoff_hz(self) -> float: ...
    @property
    def seat_calibration(self) -> bool: ...
    @property
    def calibration_samples(self) -> int: ...
    def to_dict(self) -> dict[str, Any]: ...


@final
class Estimates:
    """One cycle's estimates; torques ``(M_A, M_K)`` in N m."""

    @property
    def time_us(self) -> int: ...
    @property
    def id(self) -> tuple[float, float]: ...
    @property
    def grf(self) -> tuple[float, float]: ...
    @property
    def obs(self) -> tuple[float, float]: ...
    @property
    def disturbance(self) -> tuple[float, float]: ...
    @property
    def id_valid(self) -> bool: ...
    @property
    def grf_valid(self) -> bool: ...
    @property
    def obs_valid(self) -> bool: ...
    @property
    def obs_updated(self) -> bool: ...

@final
class Estimator:
    """The bundle: SVF + ID, GRF and the EKF observer, stepped at a fixed dt.

    The rate is the configuration's ``EstimatorConfig(dt=...)``; ``run(time_s=...)`` checks the
    data's times against it. Implausible input raises ``PlausibilityError`` (``INPUT_RANGES``).
    """

    def __new__(cls, config: EstimatorConfig | None = None) -> Self: ...
    @property
    def config(self) -> EstimatorConfig: ...
    @property
    def id_settle_samples(self) -> int: ...
    def reset(self) -> None: ...
    @property
    def samples_stepped(self) -> int: ...
    def step(
        self,
        time_us: int,
        ankle_angle: float,
        knee_flexion: float,
        toe_normal: float,
        heel_normal: float,
        toe_shear: float,
        heel_shear: float,
        ankle_valid: bool = True,
        knee_valid: bool = True,
        insole_valid: bool = True,
    ) -> Estimates: ...
    def run(
        self,
        samples: ArrayLike,
        valid: ArrayLike | None = None,
        t0_us: int | None = None,
        full: bool = True,
        time_s: ArrayLike | None = None,
    ) -> dict[str, NDArray[Any]]: ...
    @property
    def last_time_us(self) -> int | None: ...
    def state(self) -> NDArray[np.float64]: ...
    def covariance(self) -> NDArray[np.float64]: ...
    def seat_angles(self) -> tuple[float, float]: ...

@final
class NodeConfig:
    """Configuration of the node core: estimators, assist law, limits, supervisor thresholds."""

    __signature__: ClassVar[Signature]  # from the core's table

    def __new__(
        cls,
        estimator: EstimatorConfig | None = None,
        assist_ratio: float = 0.5,
        source: _Source = "OBS",
        delay_horizon_cycles: int = 5,
        hard_limit_nm: float = 120.0,
        rate_limit_nm_per_s: float = 2000.0,
        extension_band_rad: float = 0.17453292519943295,
        extension_stop_rad: float = -0.03490658503988659,
        flexion_band_rad: float = 0.17453292519943295,
        flexion_stop_rad: float = 2.2689280275926285,
        degrade_after: int = 4,
        safe_stop_after: int = 10,
        recover_after: int = 20,
        degraded_ramp_s: float = 0.1,
        safe_stop_ramp_rising_s: float = 0.3,
        safe_stop_ramp_static_s: float = 0.05,
        support_threshold_nm: float = 10.0,
        startup_cycles: int = 250,
        max_joint_speed_rad_s: float = 15.0,
        normal_force_body_weights: tuple[float, float] = (-0.2, 2.0),
        innovation_gate_rad: float = 0.01,
        innovation_cycles: int = 3,
        max_disturbance_nm: float = 150.0,
        max_disturbance_rate_nm_s: float = 5000.0,
        cycle_budget_us: float = 500.0,
        overrun_cycles: int = 5,
        self_check_cycles: int = 50,
        require_drive_feedback: bool = True,
        max_frame_age_cycles: int = 0,
    ) -> Self: ...
    @property
    def estimator(self) -> EstimatorConfig: ...
    @property
    def assist_ratio(self) -> float: ...
    @property
    def source(self) -> _Source: ...
    @property
    def delay_horizon_cycles(self) -> int: ...
    @property
    def hard_limit_nm(self) -> float: ...
    @property
    def rate_limit_nm_per_s(self) -> float: ...
    @property
    def extension_band_rad(self) -> float: ...
    @property
    def extension_stop_rad(self) -> float: ...
    @property
    def flexion_band_rad(self) -> float: ...
    @property
    def flexion_stop_rad(self) -> float: ...
    @property
    def degrade_after(self) -> int: ...
    @property
    def safe_stop_after(self) -> int: ...
    @property
    def recover_after(self) -> int: ...
    @property
    def degraded_ramp_s(self) -> float: ...
    @property
    def safe_stop_ramp_rising_s(self) -> float: ...
    @property
    def safe_stop_ramp_static_s(self) -> float: ...
    @property
    def support_threshold_nm(self) -> float: ...
    @property
    def startup_cycles(self) -> int: ...
    @property
    def max_joint_speed_rad_s(self) -> float: ...
    @property
    def normal_force_body_weights(self) -> tuple[float, float]: ...
    @property
    def innovation_gate_rad(self) -> float: ...
    @property
    def innovation_cycles(self) -> int: ...
    @property
    def max_disturbance_nm(self) -> float: ...
    @property
    def max_disturbance_rate_nm_s(self) -> float: ...
    @property
    def cycle_budget_us(self) -> float: ...
    @property
    def overrun_cycles(self) -> int: ...
    @property
    def self_check_cycles(self) -> int: ...
    @property
    def require_drive_feedback(self) -> bool: ...
    @property
    def max_frame_age_cycles(self) -> int: ...
    def to_dict(self) -> dict[str, Any]: ...


@final
class CycleResult:
    """The result of one ``NodeCore.cycle`` call."""

    @property
    def sample(self) -> int | None: ...
    @property
    def estimate_age_cycles(self) -> int | None: ...
    @property
    def samples_stepped(self) -> int: ...
    @property
    def held(self) -> bool: ...
    @property
    def stepped(
        self,
    ) -> list[
        tuple[
            int,
            bool,
            tuple[bool, bool, bool],
            list[float],
            tuple[bool, bool, bool],
        ]
    ]: ...
    @property
    def call_ns(self) -> int: ...
    @property
    def command_id(self) -> int: ...
    @property
    def command(self) -> bytes: ...
    @property
    def status(self) -> bytes | None: ...
    @property
    def verdicts(self) -> list[int]: ...
    @property
    def cycle(self) -> int: ...
    @property
    def time_us(self) -> int: ...
    @property
    def command_nm(self) -> float: ...
    @property
    def mode(self) -> _Mode: ...
    @property
    def state(self) -> _State: ...
    @property
    def fault(self) -> _Fault: ...
    @property
    def id_nm(self) -> float: ...
    @property
    def grf_nm(self) -> float: ...
    @property
    def obs_nm(self) -> float: ...
    @property
    def id_valid(self) -> bool: ...
    @property
    def grf_valid(self) -> bool: ...
    @property
    def obs_valid(self) -> bool: ...
    @property
    def inputs_valid(self) -> tuple[bool, bool, bool]: ...
    @property
    def drive_valid(self) -> bool: ...
    @property
    def motor_nm(self) -> float: ...
    @property
    def source_nm(self) -> float: ...
    @property
    def wearer_nm(self) -> float: ...
    @property
    def limit_nm(self) -> float: ...
    @property
    def rejected_total(self) -> int: ...
    @property
    def estimates(self) -> Estimates: ...

@final
class NodeCore:
    """The per-cycle core call of the node (decode, check, estimate, supervise, encode)."""

    VERDICTS: list[str]
    def __new__(cls, config: NodeConfig | None = None) -> Self: ...
    @property
    def config(self) -> NodeConfig: ...
    @property
    def state(self) -> _State: ...
    @property
    def fault(self) -> _Fault: ...
    def cycle(
        self,
        cycle: int,
        frames: list[tuple[int, bytes]],
        last_call_us: float = 0.0,
        missed_deadline: bool = False,
        sync_late: bool = False,
    ) -> CycleResult: ...
    def verdict_counts(self) -> dict[str, int]: ...
    def sync_frame(self) -> bytes: ...
    def sample_counts(self) -> dict[str, int]: ...

# --- wire (owned by the wire engineer) ---
# The CAN wire contract (python/orthosis/data/orthosis.dbc; docs/frames.md). Signal dicts use the
# DBC names; physical values in rad, N, N m; table signals as raw ints (or labels).

WIRE_BIT_RATE_BPS: int
WIRE_PROTOCOL_VERSION: int
WIRE_RE_ENABLE_KEY: int
#: The inputs' physical ranges and the checks' thresholds (crates/estimator/src/ranges.rs).
INPUT_RANGES: dict[str, float | tuple[float, float]]

def format_csv(columns: list[NDArray[Any]]) -> bytes: ...
def write_csv(fd: int, columns: list[NDArray[Any]]) -> int: ...
def csv_bad_field_count(
    path: str | os.PathLike[str], want: int, separator: int = 44
) -> int | None: ...
def quiet_load_check(
    samples: ArrayLike, valid: ArrayLike, dt_s: float, leg_weight_n: float
) -> tuple[str, int, int, float, float, bool] | None: ...
def wire_crc8(data: bytes | bytearray) -> int: ...
def wire_e2e_crc(data_id: int, data: bytes | bytearray) -> int: ...
def wire_protect(data_id: int, counter: int, data: bytes | bytearray) -> bytes: ...
def wire_frames() -> list[dict[str, Any]]: ...
def wire_encode(
    frame: str | int,
    signals: dict[str, float | int | str],
    counter: int,
    strict: bool = False,
) -> bytes: ...
def wire_decode(
    can_id: int, data: bytes | bytearray, choices: bool = False
) -> dict[str, float | int | str]: ...
def wire_encode_sample(
    sample: list[float] | tuple[float, ...],
    counter: int,
    valid: tuple[bool, bool, bool] | None = None,
    strict: bool = False,
    sync: int | None = None,
) -> list[tuple[int, bytes]]: ...
def wire_alive_counter(n: int) -> int: ...
def wire_frame_bits_nominal(data_len: int = 8) -> int: ...
def wire_frame_bits_worst_case(data_len: int = 8) -> int: ...
def wire_frame_id(name: str) -> int: ...
def wire_frame_name(can_id: int) -> str: ...

@final
class E2eState:
    """Receiving side of the E2E protection of one data ID (CRC, repetition, loss, sequence)."""

    def __new__(cls, max_delta: int = 7) -> E2eState: ...
    @property
    def max_delta(self) -> int: ...
    @property
    def last_counter(self) -> int | None: ...
    @property
    def stats(self) -> dict[str, int]: ...
    def reset(self) -> None: ...
    def check(self, data_id: int, data: bytes | bytearray) -> dict[str, int | str]: ...
