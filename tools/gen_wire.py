"""Generate the Rust frame code of the wire contract from python/orthosis/data/orthosis.dbc.

Usage::

    python tools/gen_wire.py            # rewrite what is stale of the two files below
    python tools/gen_wire.py --check    # exit 1 if either committed file is out of date

The DBC is the wire's one hand-written home. This tool writes, from it, everything of the core
that is a fact of the contract: the protocol version, the bit rate, the DLC, the CAN IDs, the
constants of fixed-value signals, one enum per value table (``VAL_TABLE_``, its labels
included), one struct per frame with its signal descriptions, its encoder and decoder, and the
dispatch over all frames (``Frame``, ``FRAMES``, ``decode_any``), into
``crates/estimator/src/wire/frames.rs``, formatted with rustfmt and starting with an
``@generated`` line; and the frames document ``docs/frames.md`` (rendered by
``tools/gen_frames_doc.py``). ``tests/test_wire.py`` renders both again and compares them with the
committed files, so ``make test`` fails while either is stale.

How a signal becomes a struct field (the DBC's own facts decide; three signal attributes name
what a DBC cannot say):

* ``CRC`` and ``AliveCounter`` are the E2E header: every frame must start with them, at bits 0-7
  and 8-11; they are written by ``protect``, not by the struct.
* A signal with a value table is the table's enum; the table is the ``VAL_TABLE_`` with the same
  values and labels, and the enum is named after it (``CommandModeTable`` -> ``CommandMode``).
* A one-bit signal without a table is a ``bool``; a scaled signal (factor or offset) an ``f64``
  in its unit; any other integer signal the smallest unsigned integer that holds its bits.
* A signal whose range is a single value is a constant, not a field: the encoder writes it, the
  decoder rejects any other value, and the value is a module constant named after the signal.
* ``GenSigKind "CounterEcho"``: the alive counter of another frame, echoed (``Option<
  AliveCounter>``; raw 15 = none).
* ``GenSigField``: the field's name (default: the signal's name in snake case, plus the unit,
  e.g. ``MotorTorque`` in Nm -> ``motor_torque_nm``).
* ``GenSigConst``: the name of its description constant (default: the field's name in upper
  case without the unit, e.g. ``ankle_angle_rad`` -> ``ANKLE_ANGLE``).

Adding a frame or a signal is an edit of the DBC and a run of this tool; the tool refuses a DBC
it cannot map (overlapping signals, a table without its ``VAL_TABLE_``, a range off the raw grid,
...) with a message naming the frame or signal. Needs cantools and rustfmt; not the native module.
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import shutil
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import cantools

ROOT = Path(__file__).resolve().parent.parent
DBC = ROOT / "python" / "orthosis" / "data" / "orthosis.dbc"
OUT = ROOT / "crates" / "estimator" / "src" / "wire" / "frames.rs"

#: The E2E header every frame starts with: (name, start bit, bits, minimum, maximum).
HEADER = (("CRC", 0, 8, 0, 255), ("AliveCounter", 8, 4, 0, 14))
#: Values of the ``GenSigKind`` attribute.
KINDS = ("", "CounterEcho")


class DbcError(ValueError):
    """The DBC says something the generator cannot map onto the core's types."""


# ---------------------------------------------------------------------------------------------
# Names
# ---------------------------------------------------------------------------------------------


def snake(name: str) -> str:
    """``KneeTorqueCommand`` -> ``knee_torque_command``; ``EStop`` -> ``estop``.

    Words split where a lower-case letter or a digit meets an upper-case one only, so a run of
    capitals stays one word.
    """
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", name).lower()


def camel(label: str) -> str:
    """``ZERO_TORQUE`` -> ``ZeroTorque``."""
    return "".join(part.capitalize() for part in label.split("_") if part)


def unit_suffix(unit: str) -> str:
    """``Nm`` -> ``_nm``; ``""`` -> ``""``."""
    letters = re.sub(r"[^0-9A-Za-z]", "", unit).lower()
    return f"_{letters}" if letters else ""


RUST_IDENT = re.compile(r"^[a-z_][a-z0-9_]*$")
RUST_CONST = re.compile(r"^[A-Z_][A-Z0-9_]*$")
RUST_TYPE = re.compile(r"^[A-Z][A-Za-z0-9]*$")


# ---------------------------------------------------------------------------------------------
# Rust literals
# ---------------------------------------------------------------------------------------------


def int_lit(value: int) -> str:
    """Spell ``value`` as a decimal literal, digits grouped by three from five digits on."""
    sign, digits = ("-", str(-value)) if value < 0 else ("", str(value))
    if len(digits) >= 5:
        head = len(digits) % 3 or 3
        groups = [digits[:head]] + [digits[i : i + 3] for i in range(head, len(digits), 3)]
        digits = "_".join(groups)
    return sign + digits


def float_lit(value: float) -> str:
    """Spell the shortest literal that reads back as the same double (Python's repr) for Rust."""
    text = repr(float(value))
    if "e" in text:
        mantissa, exp = text.split("e")
        sign = "-" if exp.startswith("-") else ""
        text = f"{mantissa}e{sign}{exp.lstrip('+-').lstrip('0') or '0'}"
    elif "." not in text:
        text += ".0"
    return text


def str_lit(text: str) -> str:
    """Spell ``text`` as a Rust string literal."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def num(value: float) -> str:
    """Spell a number for the docs: integral values without a fraction."""
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def doc(text: str, indent: str = "", prefix: str = "///") -> list[str]:
    """``///`` lines of ``text``, wrapped at 100 columns (rustfmt does not wrap comments).

    A line starting with ``* `` is a list item: its continuation lines are indented by two.
    """
    out = []
    width = 100 - len(indent) - len(prefix) - 1
    for line in text.splitlines() or [""]:
        rest = "  " if line.startswith("* ") else ""
        for part in textwrap.wrap(line, width, subsequent_indent=rest, break_on_hyphens=False) or [
            ""
        ]:
            out.append(f"{indent}{prefix} {part}".rstrip())
    return out


# ---------------------------------------------------------------------------------------------
# The model of the contract
# ---------------------------------------------------------------------------------------------


@dataclass
class Table:
    """A value table (``VAL_TABLE_``): one enum."""

    dbc_name: str
    rust_name: str
    choices: list[tuple[int, str]]  # (raw, label) in raw order
    users: list[str] = field(default_factory=list)  # "Frame.Signal"
    comments: list[str] = field(default_factory=list)


@dataclass
class Signal:
    """One payload signal and how the struct carries it."""

    name: str
    start: int
    length: int
    signed: bool
    factor: float
    offset: float
    minimum: float
    maximum: float
    raw_min: int
    raw_max: int
    unit: str
    comment: str
    kind: str  # "enum", "bool", "f64", "uint", "const", "echo"
    field: str  # struct field (the description constant's name in lower case for "const")
    const: str  # name of the SignalSpec constant
    table: Table | None = None
    rust_type: str = ""

    @property
    def var(self) -> str:
        """Local variable name in ``from_values``."""
        return self.field

    def bits(self) -> str:
        """Where the signal lies: ``byte 1 bits 4-7``, ``bytes 2-4``."""
        first, last = self.start // 8, (self.start + self.length - 1) // 8
        lo, hi = self.start % 8, (self.start + self.length - 1) % 8
        if first == last:
            if self.length == 8:
                return f"byte {first}"
            return f"byte {first} bit {lo}" if self.length == 1 else f"byte {first} bits {lo}-{hi}"
        if lo == 0 and hi == 7:
            return f"bytes {first}-{last}"
        return f"bits {self.start}-{self.start + self.length - 1}"

    def describe(self) -> str:
        """Position, type and range in one line."""
        sign = ", signed" if self.signed else ""
        where = f"`{self.name}`: {self.bits()}{sign}"
        if self.kind == "f64":
            unit = f" {self.unit}" if self.unit else ""
            return (
                f"{where}; LSB {num(self.factor)}{unit}, offset {num(self.offset)}, "
                f"{num(self.minimum)}..{num(self.maximum)}{unit}."
            )
        if self.kind == "const":
            return f"{where}; always {num(self.minimum)}."
        if self.kind == "echo":
            return f"{where}; 0..14, 15 = none."
        return f"{where}; {num(self.minimum)}..{num(self.maximum)}."


@dataclass
class Frame:
    """One frame: a struct, its ID constant and its place in the dispatch."""

    name: str
    frame_id: int
    dlc: int
    cycle_ms: int
    sender: str
    comment: str
    signals: list[Signal]

    @property
    def id_const(self) -> str:
        """Name of the frame's ID constant (``JOINT_ENCODER_ID``)."""
        return f"{snake(self.name).upper()}_ID"

    @property
    def fields(self) -> list[Signal]:
        """The signals that are struct fields (not the constants)."""
        return [s for s in self.signals if s.kind != "const"]

    @property
    def is_eq(self) -> bool:
        """Whether the struct can derive ``Eq`` (no ``f64`` field)."""
        return all(s.kind != "f64" for s in self.fields)

    def cycle(self) -> str:
        """``every 1 ms`` or ``event``."""
        return f"every {self.cycle_ms} ms" if self.cycle_ms else "event"


@dataclass
class Contract:
    """Everything the generated file says."""

    protocol_version: int
    bit_rate_bps: int
    dlc: int
    tables: list[Table]
    frames: list[Frame]

    @property
    def max_payload(self) -> int:
        """Largest number of payload signals of a frame."""
        return max(len(f.signals) for f in self.frames)


def _attr(obj: Any, name: str) -> str:
    dbc = getattr(obj, "dbc", None)
    attrs = dbc.attributes if dbc is not None else {}
    return str(attrs[name].value) if name in attrs else ""


def _raw(sig: Any, value: float) -> int:
    """Return the raw value of physical ``value``, which must lie on the raw grid (1e-6 LSB)."""
    raw = (float(value) - float(sig.offset)) / float(sig.scale)
    nearest = round(raw)
    if abs(raw - nearest) > 1e-6:
        raise DbcError(f"{sig.name}: {value} is not on the raw grid (raw {raw})")
    return int(nearest)


def _table_of(sig: Any, frame: str, tables: list[Table]) -> Table:
    choices = sorted((int(k), str(v)) for k, v in sig.choices.items())
    found = [t for t in tables if t.choices == choices]
    if len(found) != 1:
        raise DbcError(
            f"{frame}.{sig.name}: its VAL_ must equal exactly one VAL_TABLE_ ({len(found)} match)"
        )
    return found[0]


def _signal(sig: Any, frame: str, tables: list[Table]) -> Signal:
    what = f"{frame}.{sig.name}"
    if sig.byte_order != "little_endian":
        raise DbcError(f"{what}: only Intel (little-endian) signals are supported")
    if sig.is_float or sig.is_multiplexer or sig.multiplexer_ids:
        raise DbcError(f"{what}: float and multiplexed signals are not supported")
    if sig.minimum is None or sig.maximum is None:
        raise DbcError(f"{what}: needs a range [min|max]")
    unit = sig.unit or ""
    kind = _attr(sig, "GenSigKind")
    if kind not in KINDS:
        raise DbcError(f"{what}: GenSigKind {kind!r} is not one of {KINDS}")
    scaled = float(sig.scale) != 1.0 or float(sig.offset) != 0.0
    raw_min, raw_max = _raw(sig, sig.minimum), _raw(sig, sig.maximum)
    lo, hi = (
        (-(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1)
        if sig.is_signed
        else (
            0,
            (1 << sig.length) - 1,
        )
    )
    if not (lo <= raw_min <= raw_max <= hi):
        raise DbcError(f"{what}: raw range {raw_min}..{raw_max} does not fit {sig.length} bits")
    table: Table | None = None
    if sig.choices:
        table = _table_of(sig, frame, tables)
        table.users.append(what)
        if sig.comment:
            table.comments.append(f"`{sig.name}` of [`{frame}`]: {sig.comment}")
        if kind or scaled or sig.is_signed or raw_max > 255:
            raise DbcError(f"{what}: a table signal must be an unsigned raw value up to 255")
        kind, rust_type = "enum", table.rust_name
    elif kind == "CounterEcho":
        if scaled or sig.is_signed or (raw_min, raw_max, sig.length) != (0, 15, 4):
            raise DbcError(f"{what}: a CounterEcho is an unsigned 4-bit raw value 0..15")
        kind, rust_type = "echo", "Option<AliveCounter>"
    elif scaled:
        kind, rust_type = "f64", "f64"
    elif sig.is_signed:
        raise DbcError(f"{what}: signed integer signals are not supported (give a factor)")
    elif raw_min == raw_max:
        if sig.length > 32:
            raise DbcError(f"{what}: a constant wider than 32 bits is not supported")
        kind = "const"
        rust_type = "u8" if sig.length <= 8 else "u16" if sig.length <= 16 else "u32"
    elif sig.length == 1:
        kind, rust_type = "bool", "bool"
    elif sig.length <= 32:
        kind = "uint"
        rust_type = "u8" if sig.length <= 8 else "u16" if sig.length <= 16 else "u32"
    else:
        raise DbcError(f"{what}: integer signals wider than 32 bits are not supported")
    name = _attr(sig, "GenSigField") or snake(sig.name) + unit_suffix(unit)
    if not RUST_IDENT.match(name) or name == "values":
        raise DbcError(f"{what}: {name!r} is not a usable field name")
    const = _attr(sig, "GenSigConst")
    if not const:
        suffix = unit_suffix(unit)
        base = name[: -len(suffix)] if suffix and name.endswith(suffix) else name
        const = base.upper()
    if not RUST_CONST.match(const) or const in ("ID", "FRAME", "SPEC"):
        raise DbcError(f"{what}: {const!r} is not a usable constant name")
    return Signal(
        name=sig.name,
        start=int(sig.start),
        length=int(sig.length),
        signed=bool(sig.is_signed),
        factor=float(sig.scale),
        offset=float(sig.offset),
        minimum=float(sig.minimum),
        maximum=float(sig.maximum),
        raw_min=raw_min,
        raw_max=raw_max,
        unit=unit,
        comment=sig.comment or "",
        kind=kind,
        field=name,
        const=const,
        table=table,
        rust_type=rust_type,
    )


def load(dbc_path: Path = DBC) -> Contract:
    """Read the DBC and check that every frame and signal maps onto the core's types.

    Raises
    ------
    DbcError
        Naming the frame or signal the generator cannot map.
    """
    try:
        # strict: overlapping signals and signals outside the frame are errors.
        db = cantools.database.load_file(str(dbc_path), database_format="dbc", strict=True)
    except cantools.database.errors.Error as e:
        raise DbcError(str(e)) from e
    if not isinstance(db, cantools.database.can.Database) or db.dbc is None:
        raise DbcError("not a DBC database")
    attrs = db.dbc.attributes
    for key in ("ProtocolVersion", "Baudrate"):
        if key not in attrs:
            raise DbcError(f"the DBC needs the network attribute {key}")
    tables = []
    for tname, values in db.dbc.value_tables.items():
        rust = tname.removesuffix("Table")
        if not RUST_TYPE.match(rust):
            raise DbcError(f"VAL_TABLE_ {tname}: {rust!r} is not a usable type name")
        choices = sorted((int(k), str(v)) for k, v in values.items())
        variants = [camel(label) for _, label in choices]
        if len(set(variants)) != len(variants) or not all(RUST_TYPE.match(v) for v in variants):
            raise DbcError(f"VAL_TABLE_ {tname}: labels must give distinct variant names")
        tables.append(Table(tname, rust, choices))
    frames = []
    dlcs = set()
    for m in sorted(db.messages, key=lambda m: m.frame_id):
        if m.is_extended_frame or m.frame_id > 0x7FF or m.is_fd:
            raise DbcError(f"{m.name}: only classic CAN with 11-bit IDs is supported")
        if len(m.senders) != 1:
            raise DbcError(f"{m.name}: needs exactly one sender")
        if not RUST_TYPE.match(m.name):
            raise DbcError(f"{m.name}: not a usable type name")
        dlcs.add(m.length)
        sigs = sorted(m.signals, key=lambda s: s.start)
        head = [(s.name, s.start, s.length, s.minimum, s.maximum) for s in sigs[: len(HEADER)]]
        if head != [tuple(h) for h in HEADER] or any(s.is_signed for s in sigs[:2]):
            raise DbcError(f"{m.name}: must start with the E2E header {HEADER}")
        payload = [_signal(s, m.name, tables) for s in sigs[len(HEADER) :]]
        names = [s.field for s in payload] + [s.const for s in payload]
        if len(set(names)) != len(names):
            raise DbcError(f"{m.name}: field or constant names repeat")
        frames.append(
            Frame(
                name=m.name,
                frame_id=int(m.frame_id),
                dlc=int(m.length),
                cycle_ms=int(m.cycle_time or 0),
                sender=str(m.senders[0]),
                comment=m.comment or "",
                signals=payload,
            )
        )
    if len(dlcs) != 1:
        raise DbcError(f"every frame must have the same DLC (found {sorted(dlcs)})")
    unused = [t.dbc_name for t in tables if not t.users]
    if unused:
        raise DbcError(f"VAL_TABLE_ not used by any signal: {unused}")
    return Contract(
        protocol_version=int(attrs["ProtocolVersion"].value),
        bit_rate_bps=int(attrs["Baudrate"].value),
        dlc=dlcs.pop(),
        tables=tables,
        frames=frames,
    )


# ---------------------------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------------------------


def _spec(s: Signal, choices: str = "&[]") -> str:
    """Spell the ``SignalSpec`` literal of ``s``."""
    return (
        f"SignalSpec {{ name: {str_lit(s.name)}, start_bit: {s.start}, bit_len: {s.length}, "
        f"signed: {'true' if s.signed else 'false'}, factor: {float_lit(s.factor)}, "
        f"offset: {float_lit(s.offset)}, min: {float_lit(s.minimum)}, "
        f"max: {float_lit(s.maximum)}, raw_min: {int_lit(s.raw_min)}, "
        f"raw_max: {int_lit(s.raw_max)}, unit: {str_lit(s.unit)}, choices: {choices} }}"
    )


def _header_signal(name: str, start: int, length: int, lo: int, hi: int) -> Signal:
    """Describe an E2E header signal (an unsigned raw integer)."""
    return Signal(name, start, length, False, 1.0, 0.0, lo, hi, lo, hi, "", "", "uint", "", "")


_ECHO_RAW = "{this}.map_or(AliveCounter::INVALID, AliveCounter::get)"

#: How each kind of signal is written, read, turned into an ``f64`` and built from one:
#: ``{spec}`` is its description, ``{this}`` its field (or constant), ``{type}`` its Rust type,
#: ``{var}`` the ``f64`` in ``from_values``.
_CODEC: dict[str, tuple[str, str, str, str]] = {
    "enum": (
        "w.raw({spec}, i64::from({this}.raw()));",
        "r.choice({spec}, {type}::from_raw)?",
        "f64::from({this}.raw())",
        "choice_value({spec}, {var}, {type}::from_raw)?",
    ),
    "bool": (
        "w.flag({spec}, {this});",
        "r.flag({spec})?",
        "f64::from(u8::from({this}))",
        "flag_value({spec}, {var})?",
    ),
    "f64": (
        "w.physical({spec}, {this})?;",
        "r.physical({spec})?",
        "{this}",
        "non_finite_check({spec}, {var})?",
    ),
    "uint": (
        "w.raw({spec}, i64::from({this}));",
        "r.uint({spec})?",
        "f64::from({this})",
        "uint_value({spec}, {var})?",
    ),
    "echo": (
        f"w.raw({{spec}}, i64::from({_ECHO_RAW}));",
        "AliveCounter::new(r.uint({spec})?)",
        f"f64::from({_ECHO_RAW})",
        "AliveCounter::new(uint_value({spec}, {var})?)",
    ),
    # A constant is written, checked on decode and checked in from_values; it has no field.
    "const": (
        "w.raw({spec}, i64::from({this}));",
        "r.int({spec})?",
        "f64::from({this})",
        "int_value({spec}, {var})?",
    ),
}
WRITE, READ, VALUE, FROM_VALUE = range(4)


def _codec(s: Signal, what: int) -> str:
    """Spell how ``s`` is written, read, made an ``f64`` or built (``what``)."""
    this = snake(s.name).upper() if s.kind == "const" else f"self.{s.field}"
    return _CODEC[s.kind][what].format(
        spec=f"&Self::{s.const}", this=this, type=s.rust_type, var=s.var
    )


def _enum(t: Table) -> list[str]:
    out: list[str] = []
    w = out.append
    out += doc(f"Value table `{t.dbc_name}` of the DBC.")
    w("///")
    for c in t.comments:
        out += doc(f"* {c}")
    w("#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]")
    w("#[repr(u8)]")
    w(f"pub enum {t.rust_name} {{")
    for raw, label in t.choices:
        w(f"    /// `{label}` (raw {raw}).")
        w(f"    {camel(label)} = {raw},")
    w("}")
    w("")
    w(f"impl {t.rust_name} {{")
    w("    /// The DBC value table: `(raw, label)` in raw order.")
    pairs = ", ".join(f"({raw}, {str_lit(label)})" for raw, label in t.choices)
    w(f"    pub const CHOICES: &'static [(i64, &'static str)] = &[{pairs}];")
    w("")
    w("    /// The variant of `raw`, `None` if it is not in the table.")
    w("    pub const fn from_raw(raw: u8) -> Option<Self> {")
    w("        match raw {")
    for raw, label in t.choices:
        w(f"            {raw} => Some(Self::{camel(label)}),")
    w("            _ => None,")
    w("        }")
    w("    }")
    w("")
    w("    /// The raw value.")
    w("    pub const fn raw(self) -> u8 {")
    w("        self as u8")
    w("    }")
    w("")
    w("    /// The DBC label.")
    w("    pub const fn label(self) -> &'static str {")
    w("        match self {")
    for _, label in t.choices:
        w(f"            Self::{camel(label)} => {str_lit(label)},")
    w("        }")
    w("    }")
    w("}")
    w("")
    return out


def _frame(f: Frame, c: Contract) -> list[str]:
    out: list[str] = []
    w = out.append
    out += doc(f.comment)
    w("///")
    out += doc(
        f"ID 0x{f.frame_id:03X} ({f.frame_id}), DLC {f.dlc}, {f.cycle()}, sent by {f.sender}."
    )
    w(f"#[derive(Debug, Clone, Copy, PartialEq{', Eq' if f.is_eq else ''})]")
    if f.fields:
        w(f"pub struct {f.name} {{")
        for s in f.fields:
            out += doc(s.comment, "    ")
            out += doc(s.describe(), "    ")
            w(f"    pub {s.field}: {s.rust_type},")
        w("}")
    else:
        w(f"pub struct {f.name} {{}}")
    w("")
    w(f"impl {f.name} {{")
    w("    /// CAN ID.")
    w(f"    pub const ID: u16 = {f.id_const};")
    for s in f.signals:
        out += doc(s.describe(), "    ")
        choices = f"{s.table.rust_name}::CHOICES" if s.table else "&[]"
        w(f"    pub const {s.const}: SignalSpec = {_spec(s, choices)};")
    w("    /// The frame's description.")
    sigs = ", ".join(
        ["CRC_SIGNAL", "ALIVE_COUNTER_SIGNAL"] + [f"Self::{s.const}" for s in f.signals]
    )
    w(
        f"    pub const FRAME: FrameSpec = FrameSpec {{ name: {str_lit(f.name)}, id: Self::ID, "
        f"dlc: DLC, cycle_time_ms: {f.cycle_ms}, sender: {str_lit(f.sender)}, "
        f"signals: &[{sigs}] }};"
    )
    w("")
    w("    fn values(&self) -> SignalValues {")
    vals = ", ".join(_codec(s, VALUE) for s in f.signals)
    w(f"        SignalValues::from_array([{vals}])")
    w("    }")
    w("")
    w("    fn from_values(values: &[f64]) -> Result<Self, EncodeError> {")
    w(f"        let [{', '.join(s.var for s in f.signals)}] = take(values)?;")
    for s in f.signals:
        if s.kind == "const":
            w(f"        {_codec(s, FROM_VALUE)};")
    w("        Ok(Self {")
    for s in f.fields:
        w(f"            {s.field}: {_codec(s, FROM_VALUE)},")
    w("        })")
    w("    }")
    w("}")
    w("")
    w(f"impl WireFrame for {f.name} {{")
    w("    const SPEC: &'static FrameSpec = &Self::FRAME;")
    w("")
    w("    fn encode(&self, counter: AliveCounter) -> Result<Encoded, EncodeError> {")
    w(f"        let {'mut ' if f.signals else ''}w = Writer::new();")
    for s in f.signals:
        w(f"        {_codec(s, WRITE)}")
    w("        Ok(w.finish(Self::ID, counter))")
    w("    }")
    w("")
    w("    fn decode(id: u32, dlc: u8, data: &[u8]) -> Result<Self, DecodeError> {")
    var = "r" if f.signals else "_r"
    w(f"        let {var} = Reader::open(Self::ID, id, dlc, data)?;")
    for s in f.signals:
        if s.kind == "const":
            w(f"        {_codec(s, READ)};")
        else:
            w(f"        let {s.var} = {_codec(s, READ)};")
    w(f"        Ok(Self {{ {', '.join(s.field for s in f.fields)} }})")
    w("    }")
    w("}")
    w("")
    return out


def _dispatch(c: Contract) -> list[str]:
    out: list[str] = []
    w = out.append
    n = len(c.frames)
    w("/// Every frame of the contract, in ID (priority) order.")
    specs = ", ".join(f"&{f.name}::FRAME" for f in c.frames)
    w(f"pub const FRAMES: [&FrameSpec; {n}] = [{specs}];")
    w("")
    w("/// Any decoded frame of the contract.")
    w("#[derive(Debug, Clone, Copy, PartialEq)]")
    w("pub enum Frame {")
    for f in c.frames:
        w(f"    /// 0x{f.frame_id:03X}.")
        w(f"    {f.name}({f.name}),")
    w("}")
    w("")
    w("impl Frame {")
    w("    /// The frame's description.")
    w("    pub const fn spec(&self) -> &'static FrameSpec {")
    w("        match self {")
    for f in c.frames:
        w(f"            Self::{f.name}(_) => {f.name}::SPEC,")
    w("        }")
    w("    }")
    w("")
    w("    /// CAN ID.")
    w("    pub const fn id(&self) -> u16 {")
    w("        self.spec().id")
    w("    }")
    w("")
    w("    /// Encodes with the E2E header for `counter` (see [`WireFrame::encode`]).")
    w("    pub fn encode(&self, counter: AliveCounter) -> Result<Encoded, EncodeError> {")
    w("        match self {")
    for f in c.frames:
        w(f"            Self::{f.name}(f) => f.encode(counter),")
    w("        }")
    w("    }")
    w("")
    w("    /// The payload values in [`FrameSpec::payload`] order (see [`SignalValues`]).")
    w("    pub fn values(&self) -> SignalValues {")
    w("        match self {")
    for f in c.frames:
        w(f"            Self::{f.name}(f) => f.values(),")
    w("        }")
    w("    }")
    w("")
    out += doc(
        "Builds the frame with CAN ID `id` from its payload values in [`FrameSpec::payload`] "
        "order. Physical values are only checked for finiteness (encoding clamps them); table, "
        "flag and integer values must be integral and carried by their signal.",
        "    ",
    )
    w("    pub fn from_values(id: u32, values: &[f64]) -> Result<Self, EncodeError> {")
    w("        match u16::try_from(id) {")
    for f in c.frames:
        w(f"            Ok({f.id_const}) => {f.name}::from_values(values).map(Self::{f.name}),")
    w("            _ => Err(EncodeError::UnknownId { id }),")
    w("        }")
    w("    }")
    w("}")
    w("")
    out += doc(
        "Decodes any frame of the contract from its CAN ID and data (the DLC is the data's "
        "length). Never panics, for any ID and any number of bytes. Does not check the E2E header."
    )
    w("pub fn decode_any(id: u32, data: &[u8]) -> Result<Frame, DecodeError> {")
    w("    let dlc = u8::try_from(data.len()).unwrap_or(u8::MAX);")
    w("    match u16::try_from(id) {")
    for f in c.frames:
        w(f"        Ok({f.id_const}) => {f.name}::decode(id, dlc, data).map(Frame::{f.name}),")
    w("        _ => Err(DecodeError::UnknownId { id }),")
    w("    }")
    w("}")
    return out


def render_unformatted(c: Contract) -> str:
    """Render the Rust source of ``frames.rs`` (before rustfmt)."""
    out: list[str] = []
    w = out.append
    rel = DBC.relative_to(ROOT).as_posix()
    w(f"// @generated by tools/gen_wire.py from {rel}: do not edit.")
    w("// Edit the DBC and run `python tools/gen_wire.py`: `make test` fails while this file")
    w("// is stale.")
    w("")
    out += doc(
        "The frames of the wire contract, generated from the DBC: the protocol version, the bit "
        "rate, the IDs, the value tables, the frame structs with their signal descriptions, "
        "encoders and decoders, and the dispatch over every frame.",
        prefix="//!",
    )
    w("//!")
    w("//! | ID | frame | sender | cycle |")
    w("//! |---|---|---|---|")
    for f in c.frames:
        w(f"//! | 0x{f.frame_id:03X} | [`{f.name}`] | {f.sender} | {f.cycle()} |")
    w("")
    w("use super::codec::{")
    w("    choice_value, flag_value, int_value, non_finite_check, take, uint_value, DecodeError,")
    w("    EncodeError, Encoded, Reader, SignalValues, WireFrame, Writer,")
    w("};")
    w("use super::e2e::AliveCounter;")
    w("use super::spec::{FrameSpec, SignalSpec};")
    w("")
    out += doc(
        "Version of this wire contract (the DBC's `ProtocolVersion`), sent in [`EstimatorStatus`]."
    )
    w(f"pub const PROTOCOL_VERSION: u8 = {c.protocol_version};")
    w("/// Nominal bit rate of the bus (the DBC's `Baudrate`, bit/s).")
    w(f"pub const BIT_RATE_BPS: u32 = {int_lit(c.bit_rate_bps)};")
    w("/// Data length code of every frame (bytes).")
    w(f"pub const DLC: u8 = {c.dlc};")
    w("/// Length of every frame's data (bytes).")
    w(f"pub const FRAME_LEN: usize = {c.dlc};")
    out += doc(
        "Largest number of payload signals (not counting the CRC and the alive counter) in a frame."
    )
    w(f"pub const MAX_PAYLOAD_SIGNALS: usize = {c.max_payload};")
    w("")
    for f in c.frames:
        w(f"/// ID of [`{f.name}`].")
        w(f"pub const {f.id_const}: u16 = 0x{f.frame_id:03X};")
    for f in c.frames:
        for s in f.signals:
            if s.kind == "const":
                out += doc(f"The only valid value of [`{f.name}::{s.const}`]. {s.comment}")
                w(f"pub const {snake(s.name).upper()}: {s.rust_type} = {int_lit(s.raw_min)};")
    w("")
    w("/// Byte 0 of every frame: the E2E CRC.")
    w(f"pub const CRC_SIGNAL: SignalSpec = {_spec(_header_signal(*HEADER[0]))};")
    w("/// Byte 1 bits 0-3 of every frame: the E2E alive counter.")
    w(f"pub const ALIVE_COUNTER_SIGNAL: SignalSpec = {_spec(_header_signal(*HEADER[1]))};")
    w("")
    for t in c.tables:
        out += _enum(t)
    for f in c.frames:
        out += _frame(f, c)
    out += _dispatch(c)
    return "\n".join(out) + "\n"


def rustfmt(source: str) -> str:
    """Format Rust source with the toolchain's rustfmt (edition 2021, the workspace's)."""
    exe = shutil.which("rustfmt")
    if exe is None:
        raise RuntimeError("rustfmt not found: install the Rust toolchain's rustfmt component")
    done = subprocess.run(
        [exe, "--edition", "2021", "--emit", "stdout"],
        input=source,
        capture_output=True,
        text=True,
        check=False,
        cwd=ROOT,
    )
    if done.returncode != 0:
        raise RuntimeError(f"rustfmt failed on the generated code:\n{done.stderr}")
    return done.stdout


def render(dbc_path: Path = DBC) -> str:
    """Generate the formatted Rust source of ``frames.rs`` from the DBC at ``dbc_path``."""
    return rustfmt(render_unformatted(load(dbc_path)))


def _frames_doc() -> ModuleType:
    """Load the renderer of docs/frames.md (tools/gen_frames_doc.py, beside this file)."""
    path = Path(__file__).with_name("gen_frames_doc.py")
    spec = importlib.util.spec_from_file_location("gen_frames_doc", path)
    if spec is None or spec.loader is None:
        raise RuntimeError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def outputs(dbc_path: Path = DBC) -> dict[Path, str]:
    """Every file generated from the DBC at ``dbc_path``, and its text.

    The core's frame code (:data:`OUT`) and the frames document (docs/frames.md).
    """
    doc_gen = _frames_doc()
    return {OUT: render(dbc_path), doc_gen.OUT: doc_gen.render(dbc_path)}


def main(argv: list[str] | None = None) -> int:
    """Write (or with ``--check`` verify) every file generated from the DBC; the exit status."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if a file is stale")
    parser.add_argument("--dbc", type=Path, default=DBC, help="DBC file (default: the package's)")
    args = parser.parse_args(argv)
    try:
        files = outputs(args.dbc)
    except DbcError as e:
        print(f"{args.dbc}: {e}", file=sys.stderr)
        return 2
    stale = [p for p, text in files.items() if not p.exists() or p.read_text("utf-8") != text]
    if args.check:
        for path in stale:
            print(f"{path} is out of date: run python tools/gen_wire.py", file=sys.stderr)
        return 1 if stale else 0
    for path in stale:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(files[path], encoding="utf-8")
        print(f"wrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
