"""Scenario files: declarative, documented TOML configurations of one simulated experiment.

The four scenarios of the paper ship as ``orthosis/scenarios/{noise,mismatch,cop-step,
initial-angles}.toml`` (DESIGN.md section 6). A user copies one, edits it and passes its path to
``orthosis simulate --scenario PATH``; any value can also be overridden on the command line with
``--set section.key=value`` (the value is TOML: ``--set svf.cutoff_hz=20``,
``--set estimator.seat_calibration=true``, ``--set estimator.body=modified``; a bare word is taken
as a string).

Every key has a default (:data:`DEFAULTS`); a scenario file states only what differs, and an unknown
key is an error, so a typo never goes unnoticed. The ``params`` tables (``plant.params``,
``estimator.params``) override single body parameters of Table 1 by name (``m1 m2 m3 j1 j2 l1 l2
d1 d2 g`` in SI units, ``phi1_0_deg phi2_0_deg`` in degrees).
"""

from __future__ import annotations

import contextlib
import copy
import math
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from orthosis._core import BodyParams, EstimatorConfig, FootParams, Model
from orthosis.errors import ConfigError
from orthosis.sim.controller import ComputedTorqueController
from orthosis.sim.reference import MinimumJerkReference
from orthosis.sim.sensors import SensorSettings

#: The names of the paper's scenarios shipped with the package, in the paper's order (Figs. 7-10):
#: what ``--scenario all`` runs.
SCENARIO_NAMES: tuple[str, ...] = ("noise", "mismatch", "cop-step", "initial-angles")
#: The calibration recordings of :mod:`orthosis.calibration`, beyond the paper
#: (docs/calibration.md): the thigh-leading sit-to-stand and the gentle one.
CALIBRATION_SCENARIOS: tuple[str, ...] = ("calibration", "calibration-gentle")
#: Every packaged scenario.
PACKAGED_SCENARIOS: tuple[str, ...] = SCENARIO_NAMES + CALIBRATION_SCENARIOS

#: Body parameters a ``params`` table may set: SI units, initial angles in degrees.
BODY_PARAM_KEYS: tuple[str, ...] = (
    "m1",
    "m2",
    "m3",
    "j1",
    "j2",
    "l1",
    "l2",
    "d1",
    "d2",
    "g",
    "phi1_0_deg",
    "phi2_0_deg",
)

#: The core's defaults, which the scenario defaults below read (one source: the Rust core).
_CORE = EstimatorConfig()
_CORE_FOOT = FootParams()

#: The paper's observer tuning (section 5.1, read with erratum 6): Q and S as continuous densities.
PAPER_PROCESS_NOISE: tuple[float, ...] = tuple(_CORE.process_noise.tolist())
PAPER_MEASUREMENT_NOISE: tuple[float, ...] = tuple(_CORE.measurement_noise.tolist())

#: ``[foot]`` keys and the :class:`orthosis.FootParams` argument each sets.
FOOT_ARGUMENTS: dict[str, str] = {
    "mass_kg": "mass",
    "ankle_height_m": "ankle_height",
    "toe_m": "toe",
    "heel_m": "heel",
    "com_m": "com",
}

#: ``[estimator]`` keys that are :class:`orthosis.EstimatorConfig` arguments, and the argument.
ESTIMATOR_ARGUMENTS: dict[str, str] = {
    "seat": "seat",
    "seat_clearance_m": "seat_clearance",
    "grf_shear": "grf_shear",
    "grf_inertia": "grf_inertia",
    "seat_calibration": "seat_calibration",
    "calibration_samples": "calibration_samples",
    "model_shear": "model_shear",
    "model_shear_cutoff_hz": "model_shear_cutoff_hz",
}

#: Every key a scenario may set, with its default (the estimators' and the foot's from the core).
DEFAULTS: dict[str, Any] = {
    "name": "",
    "description": "",
    "figure": "",
    "seed": 0,
    "plant": {
        "body": "reference",
        "params": {},
        "seat": _CORE.seat,
        "seat_clearance_m": _CORE.seat_clearance,
    },
    "controller": {
        "kp": 400.0,
        "kd": 40.0,
        "dt_s": _CORE.dt,
        "duration_s": 3.0,
        "rise_start_s": 0.5,
        "rise_end_s": 2.0,
        "start_deg": [100.0, 5.0],
        "end_deg": [90.0, 90.0],
        "thigh_lead_s": 0.0,
    },
    "foot": {key: getattr(_CORE_FOOT, arg) for key, arg in FOOT_ARGUMENTS.items()},
    "sensors": {
        "angle_noise_rad": 0.0,
        "force_noise_n": 0.0,
        "cop_noise_m": 0.0,
        "shear": True,
        "cop_offset_m": 0.0,
        "cop_offset_time_s": 1.0,
        "cop_ramp_s": 0.0,
        "angle_quantum_rad": 0.0,
        "force_quantum_n": 0.0,
        "insole_rate_hz": 1000.0,
        "knee_axis_offset_m": [0.0, 0.0],
        "thigh_cuff_m": 0.2,
        "foot_roll_radius_m": 0.0,
    },
    "estimator": {
        "body": "reference",
        "initial_angles": "reference",
        "params": {},
        **{key: getattr(_CORE, arg) for key, arg in ESTIMATOR_ARGUMENTS.items()},
    },
    "svf": {"cutoff_hz": _CORE.cutoff_hz},
    "observer": {
        "process_noise": list(PAPER_PROCESS_NOISE),
        "measurement_noise": list(PAPER_MEASUREMENT_NOISE),
    },
}


def foot_arguments(foot: Mapping[str, Any]) -> dict[str, Any]:
    """:class:`orthosis.FootParams` keywords from a ``[foot]`` table (keys it has)."""
    return {arg: foot[key] for key, arg in FOOT_ARGUMENTS.items() if key in foot}


def estimator_arguments(
    estimator: Mapping[str, Any], svf: Mapping[str, Any], observer: Mapping[str, Any]
) -> dict[str, Any]:
    """:class:`orthosis.EstimatorConfig` keywords from resolved scenario tables.

    The body, the foot and the step are the caller's; the rest comes from ``[estimator]``,
    ``[svf]`` and ``[observer]``.
    """
    out = {arg: estimator[key] for key, arg in ESTIMATOR_ARGUMENTS.items()}
    out["cutoff_hz"] = svf["cutoff_hz"]
    for key in ("process_noise", "measurement_noise"):
        out[key] = np.asarray(observer[key], dtype=np.float64)
    return out


_BODY_CHOICES = ("reference", "modified")
_PARAMS_TABLES = {("plant", "params"), ("estimator", "params")}


def _check_value(path: str, value: Any, default: Any) -> Any:
    """Check `value` against the type of `default`; return it normalised (int -> float)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{path}: expected a finite number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    if isinstance(default, list):
        if not isinstance(value, list) or len(value) != len(default):
            raise ConfigError(f"{path}: expected a list of {len(default)} numbers, got {value!r}")
        return [
            _check_value(f"{path}[{i}]", v, float(d))
            for i, (v, d) in enumerate(zip(value, default, strict=True))
        ]
    raise ConfigError(f"{path}: unsupported default {default!r}")  # pragma: no cover


def _merge(
    target: dict[str, Any], source: Mapping[str, Any], schema: Mapping[str, Any], prefix: str
) -> None:
    for key, value in source.items():
        path = f"{prefix}{key}"
        if key not in schema:
            raise ConfigError(f"unknown scenario key {path!r} (known: {', '.join(sorted(schema))})")
        default = schema[key]
        if tuple(path.split(".")) in _PARAMS_TABLES:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{path}: expected a table")
            for pkey, pvalue in value.items():
                if pkey not in BODY_PARAM_KEYS:
                    known = ", ".join(BODY_PARAM_KEYS)
                    raise ConfigError(f"unknown body parameter {path}.{pkey} (known: {known})")
                target[key][pkey] = _check_value(f"{path}.{pkey}", pvalue, 0.0)
        elif isinstance(default, dict):
            if not isinstance(value, Mapping):
                raise ConfigError(f"{path}: expected a table")
            _merge(target[key], value, default, path + ".")
        else:
            target[key] = _check_value(path, value, default)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``--set KEY=VALUE`` override.

    Parameters
    ----------
    text : str
        ``section.key=value``; the value is parsed as TOML (``20``, ``true``, ``[1, 2]``,
        ``"modified"``), and a value that is not valid TOML is taken as a plain string.

    Returns
    -------
    key, value : str, object
        The dotted key and the parsed value.
    """
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set expects KEY=VALUE, got {text!r}")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _nest(key: str, value: Any) -> dict[str, Any]:
    parts = key.split(".")
    if any(not p for p in parts):
        raise ConfigError(f"--set: malformed key {key!r}")
    out: dict[str, Any] = {parts[-1]: value}
    for part in reversed(parts[:-1]):
        out = {part: out}
    return out


def resolve(table: Mapping[str, Any], overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Merge a scenario table and dotted overrides onto :data:`DEFAULTS`, checking every key.

    Parameters
    ----------
    table : mapping
        The scenario as read from its TOML file.
    overrides : mapping, optional
        Dotted keys (``"svf.cutoff_hz"``) to values, applied after `table`.

    Returns
    -------
    dict
        The complete, checked scenario table.
    """
    merged = copy.deepcopy(DEFAULTS)
    _merge(merged, table, DEFAULTS, "")
    for key, value in (overrides or {}).items():
        _merge(merged, _nest(key, value), DEFAULTS, "")
    return merged


def _body(base: str, params: Mapping[str, float], path: str) -> BodyParams:
    if base == "reference":
        body = BodyParams.reference()
    elif base == "modified":
        body = BodyParams.modified()
    else:
        raise ConfigError(f"{path}.body must be one of {_BODY_CHOICES}, got {base!r}")
    changes = {k: v for k, v in params.items() if not k.endswith("_deg")}
    for name in ("phi1_0", "phi2_0"):
        if f"{name}_deg" in params:
            changes[name] = math.radians(params[f"{name}_deg"])
    return body.replace(**changes) if changes else body


@dataclass(frozen=True)
class Scenario:
    """One experiment: the plant, the human controller, the sensors and the estimators.

    Build one with :func:`load_scenario`; :attr:`table` is the complete resolved configuration
    (every key, defaults filled in), which is what the run records.

    Attributes
    ----------
    name : str
        Scenario name (the file's stem unless the file sets ``name``).
    table : dict
        The resolved configuration.
    source : str
        Where it came from (a packaged name or a file path).
    """

    name: str
    table: dict[str, Any]
    source: str

    @property
    def description(self) -> str:
        """One-paragraph description from the file."""
        return str(self.table["description"])

    @property
    def figure(self) -> str:
        """The paper figure the scenario reproduces, if any."""
        return str(self.table["figure"])

    @property
    def seed(self) -> int:
        """Seed of the sensor noise."""
        return int(self.table["seed"])

    @property
    def dt_s(self) -> float:
        """Sample period in s."""
        return float(self.table["controller"]["dt_s"])

    def reference(self) -> MinimumJerkReference:
        """Build the sit-to-stand reference trajectory."""
        c = self.table["controller"]
        return MinimumJerkReference(
            start_rad=(math.radians(c["start_deg"][0]), math.radians(c["start_deg"][1])),
            end_rad=(math.radians(c["end_deg"][0]), math.radians(c["end_deg"][1])),
            rise_start_s=c["rise_start_s"],
            rise_end_s=c["rise_end_s"],
            thigh_lead_s=c["thigh_lead_s"],
        )

    def plant_body(self) -> BodyParams:
        """Build the simulated subject; its seat is balanced at the controller's start posture."""
        p = self.table["plant"]
        start = self.table["controller"]["start_deg"]
        params = {"phi1_0_deg": start[0], "phi2_0_deg": start[1], **p["params"]}
        return _body(p["body"], params, "plant")

    def plant_model(self) -> Model:
        """Build the plant's model (also the controller's: the human knows its own body)."""
        p = self.table["plant"]
        with _at("plant"):
            return Model(self.plant_body(), seat=p["seat"], seat_clearance=p["seat_clearance_m"])

    def controller(self, model: Model) -> ComputedTorqueController:
        """Build the human controller around `model`."""
        c = self.table["controller"]
        return ComputedTorqueController(model, self.reference(), kp=c["kp"], kd=c["kd"])

    def foot(self) -> FootParams:
        """Build the foot and insole geometry (the truth, and the estimators' assumption)."""
        return FootParams(**foot_arguments(self.table["foot"]))

    def sensor_settings(self) -> SensorSettings:
        """Build the settings of what the sensors add to the truth."""
        return SensorSettings(**self.table["sensors"])

    def estimator_body(self) -> BodyParams:
        """Build the estimators' body: Table 1 column, initial angles, single overrides."""
        e = self.table["estimator"]
        angles = e["initial_angles"]
        if angles == "reference":
            base = BodyParams.reference()
        elif angles == "modified":
            base = BodyParams.modified()
        else:
            raise ConfigError(
                f"estimator.initial_angles must be 'reference' or 'modified', got {angles!r}"
            )
        params = {
            "phi1_0_deg": math.degrees(base.phi1_0),
            "phi2_0_deg": math.degrees(base.phi2_0),
            **e["params"],
        }
        return _body(e["body"], params, "estimator")

    def estimator_config(self, body: BodyParams | None = None) -> EstimatorConfig:
        """Build the estimator bundle's configuration.

        Parameters
        ----------
        body : orthosis.BodyParams, optional
            Use this body instead of :meth:`estimator_body` (the Monte Carlo study's draws).

        Returns
        -------
        orthosis.EstimatorConfig
            Configuration of ID, GRF and OBS.
        """
        t = self.table
        with _at("estimator"):
            return EstimatorConfig(
                body=self.estimator_body() if body is None else body,
                foot=self.foot(),
                dt=self.dt_s,
                **estimator_arguments(t["estimator"], t["svf"], t["observer"]),
            )

    def to_toml(self) -> str:
        """Write the resolved configuration as TOML text (what a user would copy)."""
        return dump_toml(self.table)


@contextlib.contextmanager
def _at(section: str) -> Iterator[None]:
    """Prefix the core's ConfigError (an unknown seat, say) with the scenario section."""
    try:
        yield
    except ConfigError as exc:
        raise ConfigError(f"{section}: {exc}") from exc


def scenario_path(name: str) -> Path:
    """Path of a packaged scenario file.

    Parameters
    ----------
    name : str
        One of :data:`PACKAGED_SCENARIOS`.

    Returns
    -------
    pathlib.Path
        The TOML file inside the installed package.
    """
    if name not in PACKAGED_SCENARIOS:
        raise ConfigError(
            f"unknown scenario {name!r} (known: {', '.join(PACKAGED_SCENARIOS)}, or a path)"
        )
    return Path(str(resources.files("orthosis") / "scenarios" / f"{name}.toml"))


def load_scenario(
    name_or_path: str | Path,
    overrides: Mapping[str, Any] | None = None,
    seed: int | None = None,
) -> Scenario:
    """Load a packaged scenario by name, or a user's scenario file by path.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        One of :data:`PACKAGED_SCENARIOS` or the path of a TOML file.
    overrides : mapping, optional
        Dotted keys to values (``{"svf.cutoff_hz": 20}``), applied on top of the file.
    seed : int, optional
        Overrides the file's ``seed``.

    Returns
    -------
    Scenario
        The resolved scenario.
    """
    if isinstance(name_or_path, str) and name_or_path in PACKAGED_SCENARIOS:
        path = scenario_path(name_or_path)
        source = name_or_path
    else:
        path = Path(name_or_path)
        source = str(path)
        if not path.is_file():
            raise ConfigError(
                f"scenario {str(name_or_path)!r} is neither a known name "
                f"({', '.join(PACKAGED_SCENARIOS)}) nor a file"
            )
    try:
        with path.open("rb") as fh:
            table = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from exc
    all_overrides = dict(overrides or {})
    if seed is not None:
        all_overrides["seed"] = int(seed)
    resolved = resolve(table, all_overrides)
    if not resolved["name"]:
        resolved["name"] = path.stem
    return Scenario(name=resolved["name"], table=resolved, source=source)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ConfigError(f"cannot write {value!r} as TOML")  # pragma: no cover


def dump_toml(table: Mapping[str, Any], prefix: str = "") -> str:
    """Write a nested table of scalars, lists and tables as TOML.

    Parameters
    ----------
    table : mapping
        Nested dict (as :func:`resolve` returns).
    prefix : str
        Dotted name of the enclosing table (internal).

    Returns
    -------
    str
        TOML text that :func:`tomllib.loads` reads back to `table`.
    """
    lines = [f"{k} = {_toml_value(v)}" for k, v in table.items() if not isinstance(v, Mapping)]
    out = "\n".join(lines)
    for k, v in table.items():
        if isinstance(v, Mapping):
            name = f"{prefix}{k}"
            body = dump_toml(v, name + ".")
            out += f"\n\n[{name}]\n{body}" if out or prefix else f"[{name}]\n{body}"
    return out.strip("\n") + ("\n" if not prefix else "")
