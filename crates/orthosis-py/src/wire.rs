//! The wire contract (`orthosis_estimator::wire`): CRC, E2E protection and check, the
//! encode/decode of every frame with signals as dicts named exactly as in the DBC, the one
//! encoder of a sample into its frames, the alive counter and the bit timing. Every failure
//! raises `orthosis.errors.FrameError`.

use std::borrow::Cow;

use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::wire::{
    self, crc8_sae_j1850, decode_any, e2e_crc, frame_bits_nominal, frame_bits_worst_case,
    frame_spec, frame_spec_by_name, AliveCounter, E2eState, Encoded, Frame, FrameSpec,
    SampleFrames, SignalSpec, FRAMES, FRAME_LEN, INSOLE_ID, JOINT_ENCODER_ID,
};
use orthosis_estimator::{InputValidity, Sample};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList, PyString};

use crate::error::error;

fn frame_error(py: Python<'_>, msg: impl Into<String>) -> PyErr {
    error(py, "FrameError", msg)
}

/// `FrameError` with a machine-readable `kind` attribute.
fn frame_error_kind(py: Python<'_>, kind: &str, msg: impl Into<String>) -> PyErr {
    let err = frame_error(py, msg);
    // Best effort: the message alone is still a complete report.
    let _ = err.value(py).setattr("kind", kind);
    err
}

fn data_id(py: Python<'_>, id: u32) -> PyResult<u16> {
    u16::try_from(id).map_err(|_| frame_error(py, format!("data ID {id} does not fit 16 bits")))
}

fn frame8(py: Python<'_>, data: &[u8]) -> PyResult<[u8; FRAME_LEN]> {
    data.try_into().map_err(|_| {
        frame_error_kind(
            py,
            "LENGTH",
            format!("frame data must be {FRAME_LEN} bytes, got {}", data.len()),
        )
    })
}

fn counter(py: Python<'_>, raw: u8) -> PyResult<AliveCounter> {
    AliveCounter::new(raw)
        .ok_or_else(|| frame_error(py, format!("alive counter must be 0..14, got {raw}")))
}

/// The frame named by `frame` (its DBC name, or its CAN ID as an int).
fn lookup(py: Python<'_>, frame: &Bound<'_, PyAny>) -> PyResult<&'static FrameSpec> {
    if let Ok(name) = frame.cast::<PyString>() {
        let name = name.to_cow()?;
        return frame_spec_by_name(&name)
            .ok_or_else(|| frame_error(py, format!("no frame named {name:?} in the DBC")));
    }
    let id: u32 = frame
        .extract()
        .map_err(|_| frame_error(py, "`frame` must be a frame name (str) or a CAN ID (int)"))?;
    frame_spec(id).ok_or_else(|| frame_error(py, format!("unknown CAN ID 0x{id:03X}")))
}

/// The value of one signal from Python: a number, or a label of its value table.
fn signal_value(py: Python<'_>, spec: &SignalSpec, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    if let Ok(label) = v.cast::<PyString>() {
        let label = label.to_cow()?;
        return spec.raw_of_label(&label).map(|r| r as f64).ok_or_else(|| {
            frame_error(
                py,
                format!("signal {}: {label:?} is not in its value table", spec.name),
            )
        });
    }
    v.extract::<f64>().map_err(|_| {
        frame_error(
            py,
            format!("signal {}: expected a number or a label", spec.name),
        )
    })
}

fn spec_dict<'py>(py: Python<'py>, spec: &FrameSpec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", spec.name)?;
    d.set_item("id", spec.id)?;
    d.set_item("dlc", spec.dlc)?;
    d.set_item("cycle_time_ms", spec.cycle_time_ms)?;
    d.set_item("sender", spec.sender)?;
    let signals = PyList::empty(py);
    for s in spec.signals {
        let sd = PyDict::new(py);
        sd.set_item("name", s.name)?;
        sd.set_item("start_bit", s.start_bit)?;
        sd.set_item("bit_len", s.bit_len)?;
        sd.set_item("signed", s.signed)?;
        sd.set_item("factor", s.factor)?;
        sd.set_item("offset", s.offset)?;
        sd.set_item("minimum", s.min)?;
        sd.set_item("maximum", s.max)?;
        sd.set_item("raw_min", s.raw_min)?;
        sd.set_item("raw_max", s.raw_max)?;
        sd.set_item("unit", s.unit)?;
        let choices = PyDict::new(py);
        for (raw, label) in s.choices {
            choices.set_item(*raw, *label)?;
        }
        sd.set_item("choices", choices)?;
        signals.append(sd)?;
    }
    d.set_item("signals", signals)?;
    Ok(d)
}

/// CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF) of `data`; 0x4B for b"123456789".
#[pyfunction]
fn wire_crc8(data: Cow<'_, [u8]>) -> u8 {
    crc8_sae_j1850(&data)
}

/// The E2E CRC of an 8-byte frame: CRC-8/SAE-J1850 over the data ID's low byte, its high byte,
/// then bytes 1..7.
#[pyfunction]
fn wire_e2e_crc(py: Python<'_>, data_id: u32, data: Cow<'_, [u8]>) -> PyResult<u8> {
    Ok(e2e_crc(self::data_id(py, data_id)?, &frame8(py, &data)?))
}

/// Writes the E2E header into a copy of the 8-byte `data`: `counter` (0..14) into the low nibble
/// of byte 1, then the CRC into byte 0.
#[pyfunction]
fn wire_protect<'py>(
    py: Python<'py>,
    data_id: u32,
    counter: u8,
    data: Cow<'_, [u8]>,
) -> PyResult<Bound<'py, PyBytes>> {
    let mut frame = frame8(py, &data)?;
    wire::protect(
        self::data_id(py, data_id)?,
        self::counter(py, counter)?,
        &mut frame,
    );
    Ok(PyBytes::new(py, &frame))
}

/// Every frame of the contract, in ID order: dicts with name, id, dlc, cycle_time_ms, sender and
/// signals (name, start_bit, bit_len, signed, factor, offset, minimum, maximum, raw_min,
/// raw_max, unit, choices).
#[pyfunction]
fn wire_frames(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    let out = PyList::empty(py);
    for spec in FRAMES {
        out.append(spec_dict(py, spec)?)?;
    }
    Ok(out)
}

/// Encodes one frame with its E2E header.
///
/// `frame` is the DBC name or the CAN ID; `signals` maps every payload signal's DBC name (all but
/// CRC and AliveCounter) to its physical value (rad, N, N m) or, for table signals, its raw value
/// or label. Out-of-range physical values are clamped to the DBC range, or raise with
/// `strict=True`. Returns the 8 data bytes.
#[pyfunction]
#[pyo3(signature = (frame, signals, counter, strict=false))]
fn wire_encode<'py>(
    py: Python<'py>,
    frame: &Bound<'_, PyAny>,
    signals: &Bound<'_, PyDict>,
    counter: u8,
    strict: bool,
) -> PyResult<Bound<'py, PyBytes>> {
    let spec = lookup(py, frame)?;
    let counter = self::counter(py, counter)?;
    let payload = spec.payload();
    for key in signals.keys() {
        let key: String = key
            .extract()
            .map_err(|_| frame_error(py, "signal names must be str"))?;
        if !payload.iter().any(|s| s.name == key) {
            return Err(frame_error(
                py,
                format!("{} has no payload signal {key:?}", spec.name),
            ));
        }
    }
    let mut values = [0.0; wire::MAX_PAYLOAD_SIGNALS];
    for (slot, s) in values.iter_mut().zip(payload) {
        let v = signals
            .get_item(s.name)?
            .ok_or_else(|| frame_error(py, format!("{}: signal {} missing", spec.name, s.name)))?;
        *slot = signal_value(py, s, &v)?;
    }
    let values = values.get(..payload.len()).unwrap_or(&[]);
    let frame = Frame::from_values(u32::from(spec.id), values)
        .map_err(|e| frame_error(py, format!("{}: {e}", spec.name)))?;
    let enc = frame
        .encode(counter)
        .map_err(|e| frame_error(py, format!("{}: {e}", spec.name)))?;
    encoded_bytes(py, spec.name, &enc, strict)
}

/// The data of an encoded frame; with `strict`, a clamped value is an error.
fn encoded_bytes<'py>(
    py: Python<'py>,
    frame: &str,
    enc: &Encoded,
    strict: bool,
) -> PyResult<Bound<'py, PyBytes>> {
    if strict {
        if let Some(name) = enc.first_saturated {
            return Err(frame_error(
                py,
                format!(
                    "{frame}: {} signal(s) outside the DBC range, first {name}",
                    enc.saturated
                ),
            ));
        }
    }
    Ok(PyBytes::new(py, &enc.data))
}

/// Encodes one sample into the frames that carry it: ``[(JointEncoder ID, data), (Insole ID,
/// data)]``, both with alive counter `counter`.
///
/// `sample` is ``[ankle, knee_flexion, toe_normal, heel_normal, toe_shear, heel_shear]`` (rad,
/// rad, N, N, N, N), a row of ``Estimator.run``'s input; `valid` is ``(ankle, knee, insole)``
/// (default all valid): an invalid input goes out with its sensor's fault flag set. Out-of-range values are clamped to
/// the DBC range, or raise with `strict=True`; a non-finite value raises. `sync` is the counter
/// of the SYNC (KneeTorqueCommand) the sample was taken on, echoed in both frames (15: no SYNC
/// seen yet; default: `counter`, as for sensors that count their frames from the node's first
/// SYNC).
#[pyfunction]
#[pyo3(signature = (sample, counter, valid=None, strict=false, sync=None))]
fn wire_encode_sample<'py>(
    py: Python<'py>,
    sample: [f64; 6],
    counter: u8,
    valid: Option<(bool, bool, bool)>,
    strict: bool,
    sync: Option<u8>,
) -> PyResult<Vec<(u16, Bound<'py, PyBytes>)>> {
    let [ankle, knee, toe_normal_n, heel_normal_n, toe_shear_n, heel_shear_n] = sample;
    let (ankle_ok, knee_ok, insole_ok) = valid.unwrap_or((true, true, true));
    let frames = SampleFrames::new(
        &Sample {
            time_us: 0,
            ankle_angle_rad: ankle,
            knee_flexion_rad: knee,
            insole: InsoleForces {
                toe_normal_n,
                heel_normal_n,
                toe_shear_n,
                heel_shear_n,
            },
            valid: InputValidity {
                ankle: ankle_ok,
                knee: knee_ok,
                insole: insole_ok,
            },
        },
        sync_echo(py, sync, counter)?,
    );
    let [enc, ins] = frames
        .encode(self::counter(py, counter)?)
        .map_err(|e| frame_error(py, format!("sample: {e}")))?;
    Ok(vec![
        (
            JOINT_ENCODER_ID,
            encoded_bytes(py, "JointEncoder", &enc, strict)?,
        ),
        (INSOLE_ID, encoded_bytes(py, "Insole", &ins, strict)?),
    ])
}

/// The SYNC counter a sample's frames echo: `sync` (0..14, or 15 = no SYNC seen yet), or the
/// frames' own alive counter when not given.
fn sync_echo(py: Python<'_>, sync: Option<u8>, counter: u8) -> PyResult<Option<AliveCounter>> {
    match sync {
        None => Ok(Some(self::counter(py, counter)?)),
        Some(AliveCounter::INVALID) => Ok(None),
        Some(s) => Ok(Some(self::counter(py, s)?)),
    }
}

/// The alive counter of frame number `n` (0 for the first) of a sender that starts at 0 and
/// steps once per frame: 0, 1, ..., 14, 0, ...
#[pyfunction]
fn wire_alive_counter(n: u64) -> u8 {
    AliveCounter::nth(n).get()
}

/// Bits on the bus of a classic 11-bit-ID data frame with `data_len` bytes, without stuff bits
/// (111 for 8 bytes).
#[pyfunction]
#[pyo3(signature = (data_len=8))]
fn wire_frame_bits_nominal(data_len: u8) -> u32 {
    frame_bits_nominal(data_len)
}

/// Bits of the same frame with worst-case bit stuffing (135 for 8 bytes).
#[pyfunction]
#[pyo3(signature = (data_len=8))]
fn wire_frame_bits_worst_case(data_len: u8) -> u32 {
    frame_bits_worst_case(data_len)
}

/// Decodes one frame (without the E2E check; see `E2eState`).
///
/// Returns a dict of every signal by its DBC name: CRC and AliveCounter as ints, physical values
/// (rad, N, N m) as floats, flags, counters and table signals as ints (their labels with
/// `choices=True`). Raises `FrameError` for an unknown ID, a length other than 8, and raw values
/// outside the DBC range or value table.
#[pyfunction]
#[pyo3(signature = (can_id, data, choices=false))]
fn wire_decode<'py>(
    py: Python<'py>,
    can_id: u32,
    data: Cow<'_, [u8]>,
    choices: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let frame = decode_any(can_id, &data).map_err(|e| frame_error(py, e.to_string()))?;
    let spec = frame.spec();
    let d = PyDict::new(py);
    let bytes = frame8(py, &data)?;
    let [crc, status, ..] = bytes;
    d.set_item(wire::CRC_SIGNAL.name, crc)?;
    d.set_item(wire::ALIVE_COUNTER_SIGNAL.name, status & 0x0F)?;
    for (s, v) in spec.payload().iter().zip(frame.values().as_slice()) {
        let integral = s.factor == 1.0 && s.offset == 0.0;
        if integral {
            let raw = *v as i64;
            match s.label(raw) {
                Some(label) if choices => d.set_item(s.name, label)?,
                _ => d.set_item(s.name, raw)?,
            }
        } else {
            d.set_item(s.name, *v)?;
        }
    }
    Ok(d)
}

/// CAN ID of the frame called `name` in the DBC.
#[pyfunction]
fn wire_frame_id(py: Python<'_>, name: &str) -> PyResult<u16> {
    frame_spec_by_name(name)
        .map(|s| s.id)
        .ok_or_else(|| frame_error(py, format!("no frame {name:?} in the DBC")))
}

/// DBC name of the frame with CAN ID `can_id`.
#[pyfunction]
fn wire_frame_name(py: Python<'_>, can_id: u32) -> PyResult<&'static str> {
    frame_spec(can_id)
        .map(|s| s.name)
        .ok_or_else(|| frame_error(py, format!("unknown CAN ID 0x{can_id:03X}")))
}

/// The receiving side of the E2E protection of one data ID (keep one per received frame).
///
/// Parameters
/// ----------
/// max_delta : int
///     Largest accepted counter step, 1..14 (default 7: up to six lost frames in a row are
///     accepted and reported).
#[pyclass(name = "E2eState", module = "orthosis._core", skip_from_py_object)]
pub struct PyE2eState(E2eState);

// The Python signature spells the default out (so that it shows in the signature and the stub).
const _: () = assert!(E2eState::DEFAULT_MAX_DELTA == 7);

#[pymethods]
impl PyE2eState {
    #[new]
    #[pyo3(signature = (max_delta=7))]
    fn new(py: Python<'_>, max_delta: u8) -> PyResult<Self> {
        E2eState::new(max_delta)
            .map(Self)
            .ok_or_else(|| frame_error(py, format!("max_delta must be 1..14, got {max_delta}")))
    }

    /// Largest accepted counter step.
    #[getter]
    fn max_delta(&self) -> u8 {
        self.0.max_delta()
    }

    /// Counter of the last accepted frame, None before the first or after `reset()`.
    #[getter]
    fn last_counter(&self) -> Option<u8> {
        self.0.last_counter().map(AliveCounter::get)
    }

    /// Running totals: accepted, lost, length, crc, invalid_counter, repeated, wrong_sequence,
    /// rejected.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.0.stats();
        let d = PyDict::new(py);
        d.set_item("accepted", s.accepted)?;
        d.set_item("lost", s.lost)?;
        d.set_item("length", s.length)?;
        d.set_item("crc", s.crc)?;
        d.set_item("invalid_counter", s.invalid_counter)?;
        d.set_item("repeated", s.repeated)?;
        d.set_item("wrong_sequence", s.wrong_sequence)?;
        d.set_item("rejected", s.rejected())?;
        Ok(d)
    }

    /// Forgets the sequence: the next valid frame is accepted as initial.
    fn reset(&mut self) {
        self.0.reset();
    }

    /// Checks a received frame's E2E header against `data_id` and updates the sequence.
    ///
    /// Returns ``{"counter": int, "lost": int, "status": "INITIAL" | "OK" | "OK_SOME_LOST" |
    /// "RESYNC"}``; raises `FrameError` with ``kind`` one of "LENGTH", "CRC",
    /// "INVALID_COUNTER", "REPEATED", "WRONG_SEQUENCE" when the frame must not be used.
    fn check<'py>(
        &mut self,
        py: Python<'py>,
        data_id: u32,
        data: Cow<'_, [u8]>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let id = self::data_id(py, data_id)?;
        match self.0.check(id, &data) {
            Ok(ok) => {
                let d = PyDict::new(py);
                d.set_item("counter", ok.counter.get())?;
                d.set_item("lost", ok.lost)?;
                d.set_item("status", ok.status.label())?;
                Ok(d)
            }
            Err(e) => Err(frame_error_kind(py, e.kind(), e.to_string())),
        }
    }
}

/// Adds the wire functions, `E2eState` and the constants to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(wire_crc8, m)?)?;
    m.add_function(wrap_pyfunction!(wire_e2e_crc, m)?)?;
    m.add_function(wrap_pyfunction!(wire_protect, m)?)?;
    m.add_function(wrap_pyfunction!(wire_frames, m)?)?;
    m.add_function(wrap_pyfunction!(wire_encode, m)?)?;
    m.add_function(wrap_pyfunction!(wire_decode, m)?)?;
    m.add_function(wrap_pyfunction!(wire_frame_name, m)?)?;
    m.add_function(wrap_pyfunction!(wire_frame_id, m)?)?;
    m.add_function(wrap_pyfunction!(wire_encode_sample, m)?)?;
    m.add_function(wrap_pyfunction!(wire_alive_counter, m)?)?;
    m.add_function(wrap_pyfunction!(wire_frame_bits_nominal, m)?)?;
    m.add_function(wrap_pyfunction!(wire_frame_bits_worst_case, m)?)?;
    m.add_class::<PyE2eState>()?;
    m.add("WIRE_PROTOCOL_VERSION", wire::PROTOCOL_VERSION)?;
    m.add("WIRE_RE_ENABLE_KEY", wire::RE_ENABLE_KEY)?;
    m.add("WIRE_BIT_RATE_BPS", wire::BIT_RATE_BPS)?;
    Ok(())
}
