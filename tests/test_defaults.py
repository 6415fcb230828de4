"""Every default is the core's, and every configuration field is settable and readable.

The scenario defaults, the scenario files' headers, the API notes and the binding's own
signatures are read from, or checked against, the Rust core's table. Every configuration field
can be set and read from Python (none is read-only), under the name that ``to_dict`` uses.
"""

from __future__ import annotations

import ast
import inspect
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import pytest

import orthosis
from orthosis import _core
from orthosis.sim.scenarios import DEFAULTS, SCENARIO_NAMES, Scenario, resolve, scenario_path

ROOT = Path(__file__).resolve().parent.parent


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, int | float) and isinstance(b, int | float):
        return math.isclose(a, b, rel_tol=1e-12)
    return bool(a == b)


def _header_values(text: str) -> list[tuple[str, str, Any]]:
    """(section, key, value) of every ``key = value`` in the comment header of a scenario file."""
    out = []
    section = ""
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        if m := re.match(r"#\s+\[(\w+)\]", line):
            section = m.group(1)
        for key, raw in re.findall(r"(\w+) = (\"[^\"]*\"|\[[^\]]*\]|[-+0-9.e]+)", line):
            out.append((section, key, tomllib.loads(f"v = {raw}")["v"]))
    return out


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_scenario_headers_state_the_defaults(name: str) -> None:
    values = _header_values(scenario_path(name).read_text())
    assert len(values) > 15, "the header lists the defaults"
    for section, key, value in values:
        assert _same(value, DEFAULTS[section][key]), f"{name}.toml header: [{section}] {key}"


def test_a_scenario_that_sets_nothing_builds_the_cores_defaults() -> None:
    scenario = Scenario(name="empty", table=resolve({}), source="")
    assert scenario.estimator_config().to_dict() == _core.EstimatorConfig().to_dict()
    assert scenario.foot().to_dict() == _core.FootParams().to_dict()
    plant = scenario.plant_model()
    assert plant.seat == _core.EstimatorConfig().seat


def test_api_contract_example_states_the_defaults() -> None:
    text = (ROOT / "docs" / "api-contract.md").read_text()
    start = text.index("orthosis.NodeConfig(")
    block = text[start : text.index("))", start)]
    given = dict(re.findall(r"^\s+(\w+)=(.+?),\s*#", block, re.MULTILINE))
    given.pop("estimator")
    assert len(given) >= 6
    config = orthosis.NodeConfig()
    for key, raw in given.items():
        assert ast.literal_eval(raw) == getattr(config, key), f"api-contract.md: {key}"


def _default(cls: type, name: str) -> Any:
    return inspect.signature(cls).parameters[name].default


def test_the_bindings_own_signatures_use_the_cores_defaults() -> None:
    est = _core.EstimatorConfig()
    assert _default(_core.Model, "seat") == est.seat
    assert _default(_core.Model, "seat_clearance") == est.seat_clearance
    assert _default(_core.Svf, "cutoff_hz") == est.cutoff_hz
    assert _default(_core.Svf, "dt") == est.dt
    assert _default(_core.Grf, "shear") == est.grf_shear
    assert _default(_core.Grf, "inertia") == est.grf_inertia
    foot = _core.FootParams()
    assert _default(_core.FootParams, "mass") == foot.mass
    assert _default(_core.FootParams.ankle_torque, "g") == _core.BodyParams.reference().g


@pytest.mark.parametrize(
    "cls", [_core.BodyParams, _core.FootParams, _core.EstimatorConfig, _core.NodeConfig]
)
def test_signature_to_dict_and_properties_name_the_same_fields(cls: type) -> None:
    obj = _core.BodyParams.reference() if cls is _core.BodyParams else cls()
    d = obj.to_dict()
    assert list(inspect.signature(cls).parameters) == list(d)
    for name in d:
        assert isinstance(getattr(cls, name), property), name
        assert (getattr(cls, name).__doc__ or "").strip(), f"{name} has no docstring"
        assert name in (cls.__doc__ or ""), f"{name} not in the class docstring"


def test_node_config_round_trips_through_to_dict() -> None:
    d = orthosis.NodeConfig().to_dict()
    estimator = _core.EstimatorConfig(
        body=_core.BodyParams(**d["estimator"]["body"]),
        foot=_core.FootParams(**d["estimator"]["foot"]),
        **{k: v for k, v in d["estimator"].items() if k not in ("body", "foot")},
    )
    rest = {k: v for k, v in d.items() if k != "estimator"}
    again = orthosis.NodeConfig(estimator=estimator, **rest)
    assert again.to_dict() == d


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("require_drive_feedback", False),
        ("support_threshold_nm", 5.0),
        ("normal_force_body_weights", (-0.1, 1.5)),
        ("innovation_cycles", 7),
        ("overrun_cycles", 64),
        ("max_frame_age_cycles", 2),
        ("extension_band_rad", 0.2),
        ("extension_stop_rad", -0.05),
        ("flexion_band_rad", 0.3),
        ("flexion_stop_rad", 2.0),
        ("degrade_after", 5),
        ("startup_cycles", 0),
    ],
)
def test_every_node_field_is_settable_and_readable(name: str, value: Any) -> None:
    config = orthosis.NodeConfig(**{name: value})
    assert getattr(config, name) == value
    assert config.to_dict()[name] == value
    assert orthosis.NodeCore(config).config.to_dict()[name] == value


def test_require_drive_feedback_default_is_the_cores() -> None:
    assert orthosis.NodeConfig().require_drive_feedback is True
    assert orthosis.NodeConfig(require_drive_feedback=False).require_drive_feedback is False


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"overrun_cycles": 65}, "overrun_cycles"),
        ({"overrun_cycles": 0}, "overrun_cycles"),
        ({"innovation_cycles": 0}, "innovation_cycles"),
        ({"normal_force_body_weights": (2.0, 1.0)}, "normal_force_body_weights"),
        ({"max_frame_age_cycles": 256}, "max_frame_age_cycles"),
        ({"support_threshold_nm": -1.0}, "support_threshold_nm"),
        ({"extension_band_rad": 0.0}, "extension_band_rad"),
        ({"startup_cycles": 2**70}, "startup_cycles"),
    ],
)
def test_the_new_fields_are_checked_by_the_core(kw: dict[str, Any], match: str) -> None:
    with pytest.raises(orthosis.ParameterError, match=match):
        orthosis.NodeConfig(**kw)


def test_unknown_keywords_and_positional_overflow_are_type_errors() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'hard_limit'"):
        orthosis.NodeConfig(hard_limit=1.0)
    with pytest.raises(TypeError, match="at most 5 positional"):
        orthosis.FootParams(1.0, 0.1, 0.1, 0.1, 0.1, 0.1)
    with pytest.raises(TypeError, match="multiple values"):
        orthosis.FootParams(1.0, mass=1.0)
    with pytest.raises(TypeError, match="missing required argument: 'l2'"):
        orthosis.BodyParams(4.0, 10.3, 35.7, 0.367, 0.551, 0.5)
    with pytest.raises(orthosis.ParameterError, match="unknown body parameter `m4`"):
        orthosis.BodyParams.reference().replace(m4=1.0)
