"""The stub ``orthosis/_core.pyi`` against the built module, member by member.

stubtest (``make lint``) checks the names; this checks what it does not: every parameter of every
function, method and constructor (name, kind, default value and, where the module states one, the
annotation: the configuration classes' ``__signature__`` comes from the core's table), and every
return type, by calling each member on real objects and checking the value against the stub's
annotation. A member the stub declares without a sample call here fails the test, so a new member
is checked from its first commit.
"""

from __future__ import annotations

import ast
import inspect
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import orthosis
from orthosis import _core

STUB = Path(orthosis.__file__).with_name("_core.pyi")
TREE = ast.parse(STUB.read_text())

#: `_Name: TypeAlias = ...` of the stub.
ALIASES: dict[str, ast.expr] = {
    node.target.id: node.value
    for node in TREE.body
    if isinstance(node, ast.AnnAssign)
    and isinstance(node.target, ast.Name)
    and ast.unparse(node.annotation) == "TypeAlias"
    and node.value is not None
}


def _write_csv_to_devnull() -> int:
    fd = os.open(os.devnull, os.O_WRONLY)
    try:
        return _core.write_csv(fd, [np.array([0.5]), np.array([1], dtype=np.int8)])
    finally:
        os.close(fd)


CLASSES: dict[str, ast.ClassDef] = {n.name: n for n in TREE.body if isinstance(n, ast.ClassDef)}
FUNCTIONS: dict[str, ast.FunctionDef] = {
    n.name: n for n in TREE.body if isinstance(n, ast.FunctionDef)
}

ENC = 0x100  # any ID; the frames below only need to be 8 bytes


def _resolve(node: ast.expr) -> ast.expr:
    """Return the annotation with the stub's aliases substituted."""

    class Sub(ast.NodeTransformer):
        def visit_Name(self, n: ast.Name) -> ast.AST:
            return _resolve(ALIASES[n.id]) if n.id in ALIASES else n

    return Sub().visit(ast.parse(ast.unparse(node), mode="eval").body)


def _norm(text: str) -> str:
    return ast.unparse(ast.parse(text, mode="eval"))


# --- Signatures -------------------------------------------------------------------------------


def _stub_params(fn: ast.FunctionDef) -> list[tuple[str, str, ast.expr | None, ast.expr | None]]:
    """(name, kind, annotation, default) of a stub function, without self/cls."""
    a = fn.args
    out: list[tuple[str, str, ast.expr | None, ast.expr | None]] = []
    positional = a.posonlyargs + a.args
    defaults: list[ast.expr | None] = [None] * (len(positional) - len(a.defaults)) + list(
        a.defaults
    )
    for i, (arg, d) in enumerate(zip(positional, defaults, strict=True)):
        kind = "POSITIONAL_ONLY" if i < len(a.posonlyargs) else "POSITIONAL_OR_KEYWORD"
        out.append((arg.arg, kind, arg.annotation, d))
    if a.vararg:
        out.append((a.vararg.arg, "VAR_POSITIONAL", a.vararg.annotation, None))
    for arg, kd in zip(a.kwonlyargs, a.kw_defaults, strict=True):
        out.append((arg.arg, "KEYWORD_ONLY", arg.annotation, kd))
    if a.kwarg:
        out.append((a.kwarg.arg, "VAR_KEYWORD", a.kwarg.annotation, None))
    if out and out[0][0] in ("self", "cls"):
        out = out[1:]
    return out


def _check_signature(where: str, fn: ast.FunctionDef, runtime: Any) -> None:
    sig = inspect.signature(runtime)
    rt = [p for p in sig.parameters.values() if p.name not in ("self", "cls", "$self", "$cls")]
    st = _stub_params(fn)
    assert [p.name for p in rt] == [s[0] for s in st], f"{where}: parameter names"
    for p, (name, kind, ann, default) in zip(rt, st, strict=True):
        # A parameter the stub marks positional-only ("/") may be either at runtime.
        if kind != "POSITIONAL_ONLY":
            assert p.kind.name == kind, f"{where}({name}): kind {p.kind.name} vs stub {kind}"
        if p.default is inspect.Parameter.empty:
            assert default is None, f"{where}({name}): the stub has a default, the module none"
        else:
            assert default is not None, f"{where}({name}): the module has a default, the stub none"
            assert ast.literal_eval(default) == p.default, (
                f"{where}({name}): stub default {ast.unparse(default)} vs module {p.default!r}"
            )
        if p.annotation is not inspect.Parameter.empty:
            assert ann is not None, f"{where}({name}): no annotation in the stub"
            assert ast.unparse(_resolve(ann)) == _norm(p.annotation), (
                f"{where}({name}): stub {ast.unparse(_resolve(ann))} vs module {p.annotation}"
            )


def test_every_stub_name_is_in_the_module_and_back() -> None:
    declared = set(CLASSES) | set(FUNCTIONS)
    declared |= {
        n.target.id
        for n in TREE.body
        if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)
    } - set(ALIASES)
    public = {n for n in dir(_core) if not n.startswith("_")} | {"__version__"}
    assert declared == public


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_function_signatures(name: str) -> None:
    _check_signature(name, FUNCTIONS[name], getattr(_core, name))


def _methods(cls: ast.ClassDef) -> list[ast.FunctionDef]:
    return [n for n in cls.body if isinstance(n, ast.FunctionDef)]


def _is_property(fn: ast.FunctionDef) -> bool:
    return any(ast.unparse(d) == "property" for d in fn.decorator_list)


METHODS = [
    (c.name, fn.name)
    for c in CLASSES.values()
    for fn in _methods(c)
    if not _is_property(fn) and not fn.name.startswith("__")
]


@pytest.mark.parametrize("cls", sorted(CLASSES))
def test_constructor_signatures(cls: str) -> None:
    new = next((f for f in _methods(CLASSES[cls]) if f.name == "__new__"), None)
    if new is None:  # results: not constructible from Python
        with pytest.raises(TypeError):
            getattr(_core, cls)()
        return
    _check_signature(f"{cls}()", new, getattr(_core, cls))


@pytest.mark.parametrize(("cls", "method"), METHODS)
def test_method_signatures(cls: str, method: str) -> None:
    fn = next(f for f in _methods(CLASSES[cls]) if f.name == method)
    _check_signature(f"{cls}.{method}", fn, getattr(getattr(_core, cls), method))


@pytest.mark.parametrize("cls", sorted(CLASSES))
def test_properties_match_the_module(cls: str) -> None:
    declared = {f.name for f in _methods(CLASSES[cls]) if _is_property(f)}
    runtime = {
        n for n, v in vars(getattr(_core, cls)).items() if not n.startswith("_") and (
            isinstance(v, property) or type(v).__name__ == "getset_descriptor"
        )
    }
    assert declared == runtime


# --- Return types -------------------------------------------------------------------------------


def _conforms(value: Any, node: ast.expr, owner: type | None) -> bool:
    node = _resolve(node)
    text = ast.unparse(node)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitOr):
        return _conforms(value, node.left, owner) or _conforms(value, node.right, owner)
    if isinstance(node, ast.Constant) and node.value is None:
        return value is None
    if isinstance(node, ast.Name):
        simple: dict[str, Callable[[Any], bool]] = {
            "float": lambda v: type(v) is float,
            "int": lambda v: type(v) is int,
            "bool": lambda v: type(v) is bool,
            "str": lambda v: type(v) is str,
            "bytes": lambda v: type(v) is bytes,
            "object": lambda v: True,
            "Any": lambda v: True,
            "Self": lambda v: owner is not None and type(v) is owner,
        }
        if node.id in simple:
            return simple[node.id](value)
        return type(value) is getattr(_core, node.id)
    assert isinstance(node, ast.Subscript), f"unsupported annotation {text}"
    head = ast.unparse(node.value)
    args = list(node.slice.elts) if isinstance(node.slice, ast.Tuple) else [node.slice]
    if head == "Literal":
        return any(value == ast.literal_eval(a) and type(value) is type(ast.literal_eval(a))
                   for a in args)
    if head == "tuple":
        return (
            type(value) is tuple
            and len(value) == len(args)
            and all(_conforms(v, a, owner) for v, a in zip(value, args, strict=True))
        )
    if head == "list":
        return type(value) is list and all(_conforms(v, args[0], owner) for v in value)
    if head == "dict":
        return type(value) is dict and all(
            _conforms(k, args[0], owner) and _conforms(v, args[1], owner)
            for k, v in value.items()
        )
    if head == "NDArray":
        want = ast.unparse(args[0])
        return type(value) is np.ndarray and (
            want == "Any" or value.dtype == np.dtype(getattr(np, want.split(".")[-1]))
        )
    raise AssertionError(f"unsupported annotation {text}")


def _objects() -> dict[str, Any]:
    body = _core.BodyParams.reference()
    est = _core.Estimator()
    core = _core.NodeCore()
    result = core.cycle(0, [(ENC, bytes(8))])
    return {
        "BodyParams": body,
        "FootParams": _core.FootParams(),
        "Model": _core.Model(body),
        "Grf": _core.Grf(body),
        "Svf": _core.Svf(),
        "EstimatorConfig": _core.EstimatorConfig(),
        "Estimator": est,
        "Estimates": est.step(0, 1.745, 1.658, 60.0, 40.0, 0.0, 0.0),
        "NodeConfig": _core.NodeConfig(),
        "NodeCore": core,
        "CycleResult": result,
        "E2eState": _core.E2eState(),
    }


Q = [1.745, 0.087]
Z = [0.0, 0.0]
DATA = _core.wire_protect(0x010, 0, bytes(8))

#: One call of every method and function, with arguments that work.
CALLS: dict[str, Callable[[dict[str, Any]], Any]] = {
    "BodyParams.reference": lambda o: _core.BodyParams.reference(),
    "BodyParams.modified": lambda o: _core.BodyParams.modified(),
    "BodyParams.to_dict": lambda o: o["BodyParams"].to_dict(),
    "BodyParams.replace": lambda o: o["BodyParams"].replace(m1=5.0),
    "FootParams.to_dict": lambda o: o["FootParams"].to_dict(),
    "FootParams.centre_of_pressure": lambda o: o["FootParams"].centre_of_pressure(60.0, 40.0),
    "FootParams.ankle_torque": lambda o: o["FootParams"].ankle_torque(1.0, 100.0, 0.02),
    "FootParams.ground_reaction": lambda o: o["FootParams"].ground_reaction([0.0, 500.0], 2.0),
    "FootParams.split": lambda o: o["FootParams"].split(1.0, 500.0, 0.02),
    "Model.positions": lambda o: o["Model"].positions(Q),
    "Model.mass_matrix": lambda o: o["Model"].mass_matrix(Q),
    "Model.bias": lambda o: o["Model"].bias(Q, Z),
    "Model.torque_matrix": lambda o: o["Model"].torque_matrix(),
    "Model.seat_matrix": lambda o: o["Model"].seat_matrix(Q),
    "Model.seat_forces": lambda o: o["Model"].seat_forces(Q),
    "Model.forward": lambda o: o["Model"].forward(Q, Z, Z),
    "Model.inverse": lambda o: o["Model"].inverse(Q, Z, Z),
    "Model.ankle_reaction": lambda o: o["Model"].ankle_reaction(Q, Z, Z),
    "Model.energy": lambda o: o["Model"].energy(Q, Z),
    "Model.base_parameters": lambda o: o["Model"].base_parameters(),
    "Model.regressor": lambda o: o["Model"].regressor([Q], [Z], [Z]),
    "Model.seat_regressor": lambda o: o["Model"].seat_regressor([Q]),
    "Grf.torques": lambda o: o["Grf"].torques(60.0, 40.0, 0.0, 0.0, 1.745),
    "Svf.run": lambda o: o["Svf"].run(np.zeros(5)),
    "EstimatorConfig.to_dict": lambda o: o["EstimatorConfig"].to_dict(),
    "Estimator.reset": lambda o: o["Estimator"].reset(),
    "Estimator.step": lambda o: o["Estimator"].step(1000, 1.745, 1.658, 60.0, 40.0, 0.0, 0.0),
    "Estimator.run": lambda o: o["Estimator"].run(np.zeros((3, 6))),
    "Estimator.state": lambda o: o["Estimator"].state(),
    "Estimator.covariance": lambda o: o["Estimator"].covariance(),
    "Estimator.seat_angles": lambda o: o["Estimator"].seat_angles(),
    "NodeConfig.to_dict": lambda o: o["NodeConfig"].to_dict(),
    "NodeCore.cycle": lambda o: o["NodeCore"].cycle(1, []),
    "NodeCore.verdict_counts": lambda o: o["NodeCore"].verdict_counts(),
    "NodeCore.sync_frame": lambda o: o["NodeCore"].sync_frame(),
    "NodeCore.sample_counts": lambda o: o["NodeCore"].sample_counts(),
    "E2eState.reset": lambda o: o["E2eState"].reset(),
    "E2eState.check": lambda o: o["E2eState"].check(0x010, DATA),
    "format_csv": lambda o: _core.format_csv([np.array([0.5, 1e16]), np.array([True, False])]),
    "write_csv": lambda o: _write_csv_to_devnull(),
    "csv_bad_field_count": lambda o: _core.csv_bad_field_count(STUB, 0),
    "quiet_load_check": lambda o: _core.quiet_load_check(
        np.tile([1.745, 1.658, 2.4, 7.9, 0.0, 0.0], (250, 1)), np.ones((250, 3), bool), 1e-3, 504.7
    ),
    "wire_crc8": lambda o: _core.wire_crc8(b"123456789"),
    "wire_e2e_crc": lambda o: _core.wire_e2e_crc(0x010, DATA),
    "wire_protect": lambda o: _core.wire_protect(0x010, 0, bytes(8)),
    "wire_frames": lambda o: _core.wire_frames(),
    "wire_encode": lambda o: _core.wire_encode("EStop", {"EStopSource": 0}, 0),
    "wire_decode": lambda o: _core.wire_decode(
        _core.wire_frames()[0]["id"], _core.wire_encode(_core.wire_frames()[0]["name"], {
            s["name"]: 0 for s in _core.wire_frames()[0]["signals"]
            if s["name"] not in ("CRC", "AliveCounter")
        }, 0)
    ),
    "wire_frame_name": lambda o: _core.wire_frame_name(_core.wire_frames()[0]["id"]),
    "wire_frame_id": lambda o: _core.wire_frame_id(_core.wire_frames()[0]["name"]),
    "wire_encode_sample": lambda o: _core.wire_encode_sample([1.745, 1.658, 60, 40, 0, 0], 0),
    "wire_alive_counter": lambda o: _core.wire_alive_counter(20),
    "wire_frame_bits_nominal": lambda o: _core.wire_frame_bits_nominal(),
    "wire_frame_bits_worst_case": lambda o: _core.wire_frame_bits_worst_case(8),
}


def _members() -> list[tuple[str, ast.FunctionDef | ast.AnnAssign, str | None]]:
    out: list[tuple[str, ast.FunctionDef | ast.AnnAssign, str | None]] = []
    for c in CLASSES.values():
        for n in c.body:
            if isinstance(n, ast.FunctionDef) and not n.name.startswith("__"):
                out.append((f"{c.name}.{n.name}", n, c.name))
            elif isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name):
                if not n.target.id.startswith("__"):  # __signature__: checked above
                    out.append((f"{c.name}.{n.target.id}", n, c.name))
    for f in FUNCTIONS.values():
        out.append((f.name, f, None))
    for n in TREE.body:
        if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name):
            if n.target.id not in ALIASES:
                out.append((n.target.id, n, None))
    return out


MEMBERS = _members()


def test_every_method_has_a_sample_call() -> None:
    calls = {q for q, n, _ in MEMBERS if isinstance(n, ast.FunctionDef) and not _is_property(n)}
    assert calls == set(CALLS), "add or remove sample calls in CALLS"


@pytest.mark.parametrize(("qualname", "node", "owner"), MEMBERS, ids=[m[0] for m in MEMBERS])
def test_return_types(
    qualname: str, node: ast.FunctionDef | ast.AnnAssign, owner: str | None
) -> None:
    objects = _objects()
    cls = getattr(_core, owner) if owner else None
    name = qualname.rsplit(".", 1)[-1]
    if isinstance(node, ast.AnnAssign):
        value = getattr(cls if cls is not None else _core, name)
        ann = node.annotation
    elif _is_property(node):
        assert owner is not None
        value = getattr(objects[owner], name)
        assert node.returns is not None
        ann = node.returns
    else:
        value = CALLS[qualname](objects)
        assert node.returns is not None, f"{qualname}: no return annotation"
        ann = node.returns
    assert _conforms(value, ann, cls), (
        f"{qualname} returned {value!r} ({type(value).__name__}), the stub says "
        f"{ast.unparse(_resolve(ann))}"
    )


def test_literal_labels_are_the_cores() -> None:
    """The stub's Literal types name exactly the labels of the core (and of the DBC tables)."""

    def labels(alias: str) -> list[Any]:
        node = ALIASES[alias]
        assert isinstance(node, ast.Subscript)
        elts = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
        return [ast.literal_eval(e) for e in elts]

    tables = {
        s["name"]: list(s["choices"].values()) for f in _core.wire_frames() for s in f["signals"]
    }
    assert labels("_Mode") == tables["Mode"]
    assert labels("_State") == tables["EstimatorState"]
    assert labels("_Fault") == tables["FaultCode"]
    sig = inspect.signature(_core.NodeConfig).parameters
    assert ast.unparse(ALIASES["_Source"]) == _norm(sig["source"].annotation)
    sig = inspect.signature(_core.EstimatorConfig).parameters
    assert ast.unparse(ALIASES["_Seat"]) == _norm(sig["seat"].annotation)
