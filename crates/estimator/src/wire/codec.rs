//! The codec of the frames: the bit-level writer and reader that the generated encoders and
//! decoders of [`frames`](super::frames) call, the [`WireFrame`] trait they implement, the
//! generic bridge to `f64` values (for bindings and tools) and the codec's errors.

use core::fmt;

use super::e2e::{protect, AliveCounter};
use super::frames::{ALIVE_COUNTER_SIGNAL, DLC, FRAME_LEN, MAX_PAYLOAD_SIGNALS};
use super::spec::{FrameSpec, SignalSpec};

/// A frame of the contract: typed physical values with an E2E-protected 8-byte encoding.
pub trait WireFrame: Sized {
    /// The frame's description (mirror of the DBC).
    const SPEC: &'static FrameSpec;

    /// Encodes with the E2E header for `counter`. Physical values outside the DBC range are
    /// clamped (reported in [`Encoded`]); non-finite values are an error.
    fn encode(&self, counter: AliveCounter) -> Result<Encoded, EncodeError>;

    /// Decodes a received frame; `id` is the received CAN ID, `dlc` its data length code.
    /// Does not check the E2E header ([`E2eState::check`] does).
    fn decode(id: u32, dlc: u8, data: &[u8]) -> Result<Self, DecodeError>;
}

/// Why bytes could not be decoded into a frame. A frame that fails is not to be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// No frame of the contract has this ID.
    UnknownId {
        /// Received ID.
        id: u32,
    },
    /// The bytes were handed to the decoder of another frame.
    WrongId {
        /// ID of the decoder.
        expected: u16,
        /// Received ID.
        received: u32,
    },
    /// The DLC is not [`DLC`].
    Dlc {
        /// Received DLC.
        dlc: u8,
    },
    /// The data is not [`FRAME_LEN`] bytes long.
    Length {
        /// Received length (bytes).
        len: usize,
    },
    /// A raw value outside the DBC range.
    OutOfRange {
        /// Signal name.
        signal: &'static str,
        /// Raw value.
        raw: i64,
    },
    /// A raw value that is not in the signal's value table.
    InvalidValue {
        /// Signal name.
        signal: &'static str,
        /// Raw value.
        raw: i64,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnknownId { id } => write!(f, "unknown CAN ID 0x{id:03X}"),
            Self::WrongId { expected, received } => {
                write!(
                    f,
                    "CAN ID 0x{received:03X} given to the decoder of 0x{expected:03X}"
                )
            }
            Self::Dlc { dlc } => write!(f, "DLC {dlc}, expected {DLC}"),
            Self::Length { len } => write!(f, "data length {len}, expected {FRAME_LEN}"),
            Self::OutOfRange { signal, raw } => {
                write!(f, "signal {signal}: raw value {raw} outside the DBC range")
            }
            Self::InvalidValue { signal, raw } => {
                write!(f, "signal {signal}: raw value {raw} not in the value table")
            }
        }
    }
}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// A physical value is NaN or infinite.
    NonFinite {
        /// Signal name.
        signal: &'static str,
    },
    /// A value (of a table, flag or counter signal) that the signal cannot carry.
    InvalidValue {
        /// Signal name.
        signal: &'static str,
    },
    /// [`Frame::from_values`] got the wrong number of values.
    SignalCount {
        /// Payload signals of the frame.
        expected: usize,
        /// Values given.
        received: usize,
    },
    /// No frame of the contract has this ID.
    UnknownId {
        /// The ID.
        id: u32,
    },
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite { signal } => write!(f, "signal {signal}: value is not finite"),
            Self::InvalidValue { signal } => {
                write!(f, "signal {signal}: value cannot be carried by the signal")
            }
            Self::SignalCount { expected, received } => {
                write!(
                    f,
                    "{received} signal values given, the frame has {expected}"
                )
            }
            Self::UnknownId { id } => write!(f, "unknown CAN ID 0x{id:03X}"),
        }
    }
}

/// An encoded, E2E-protected frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Encoded {
    /// The frame's data, CRC in byte 0 and counter in byte 1.
    pub data: [u8; FRAME_LEN],
    /// Number of physical values that were clamped to their DBC range.
    pub saturated: u8,
    /// Name of the first clamped signal.
    pub first_saturated: Option<&'static str>,
}

impl Encoded {
    /// Whether any value was clamped.
    pub const fn is_saturated(&self) -> bool {
        self.saturated != 0
    }
}

// Bit-level writer and reader

/// Collects the signals of one frame into its 64-bit word.
pub(super) struct Writer {
    word: u64,
    saturated: u8,
    first_saturated: Option<&'static str>,
}

impl Writer {
    pub(super) const fn new() -> Self {
        Self {
            word: 0,
            saturated: 0,
            first_saturated: None,
        }
    }

    pub(super) fn raw(&mut self, spec: &SignalSpec, raw: i64) {
        self.word |= spec.raw_to_bits(raw);
    }

    pub(super) fn physical(&mut self, spec: &SignalSpec, value: f64) -> Result<(), EncodeError> {
        let (raw, clamped) = spec.raw_from_physical(value)?;
        if clamped {
            self.saturated = self.saturated.saturating_add(1);
            if self.first_saturated.is_none() {
                self.first_saturated = Some(spec.name);
            }
        }
        self.raw(spec, raw);
        Ok(())
    }

    pub(super) fn flag(&mut self, spec: &SignalSpec, value: bool) {
        self.raw(spec, i64::from(value));
    }

    pub(super) fn finish(self, id: u16, counter: AliveCounter) -> Encoded {
        let mut data = self.word.to_le_bytes();
        protect(id, counter, &mut data);
        Encoded {
            data,
            saturated: self.saturated,
            first_saturated: self.first_saturated,
        }
    }
}

/// Reads the signals of one received frame from its 64-bit word.
pub(super) struct Reader {
    word: u64,
}

impl Reader {
    /// Checks ID, DLC and length, and the alive counter's range.
    pub(super) fn open(expected: u16, id: u32, dlc: u8, data: &[u8]) -> Result<Self, DecodeError> {
        if id != u32::from(expected) {
            return Err(DecodeError::WrongId {
                expected,
                received: id,
            });
        }
        if dlc != DLC {
            return Err(DecodeError::Dlc { dlc });
        }
        let bytes: [u8; FRAME_LEN] = data
            .try_into()
            .map_err(|_| DecodeError::Length { len: data.len() })?;
        let reader = Self {
            word: u64::from_le_bytes(bytes),
        };
        reader.int(&ALIVE_COUNTER_SIGNAL)?;
        Ok(reader)
    }

    pub(super) fn int(&self, spec: &SignalSpec) -> Result<i64, DecodeError> {
        let raw = spec.raw_from_word(self.word);
        if spec.raw_in_range(raw) {
            Ok(raw)
        } else {
            Err(DecodeError::OutOfRange {
                signal: spec.name,
                raw,
            })
        }
    }

    pub(super) fn physical(&self, spec: &SignalSpec) -> Result<f64, DecodeError> {
        self.int(spec).map(|raw| spec.physical(raw))
    }

    pub(super) fn flag(&self, spec: &SignalSpec) -> Result<bool, DecodeError> {
        self.int(spec).map(|raw| raw != 0)
    }

    pub(super) fn choice<T>(
        &self,
        spec: &SignalSpec,
        from_raw: fn(u8) -> Option<T>,
    ) -> Result<T, DecodeError> {
        let raw = spec.raw_from_word(self.word);
        u8::try_from(raw)
            .ok()
            .and_then(from_raw)
            .ok_or(DecodeError::InvalidValue {
                signal: spec.name,
                raw,
            })
    }

    /// An unsigned integer signal as `T` (`u8`, `u16`, `u32`).
    pub(super) fn uint<T: TryFrom<i64>>(&self, spec: &SignalSpec) -> Result<T, DecodeError> {
        let raw = self.int(spec)?;
        T::try_from(raw).map_err(|_| DecodeError::OutOfRange {
            signal: spec.name,
            raw,
        })
    }
}

// Generic physical-value bridge (for bindings and tools)

/// The payload signal values of a frame in [`FrameSpec::payload`] order, as `f64` (physical
/// values for scaled signals; raw values for flags, tables and counters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalValues {
    values: [f64; MAX_PAYLOAD_SIGNALS],
    len: usize,
}

impl SignalValues {
    pub(super) fn from_array<const N: usize>(values: [f64; N]) -> Self {
        let mut out = [0.0; MAX_PAYLOAD_SIGNALS];
        for (slot, v) in out.iter_mut().zip(values) {
            *slot = v;
        }
        Self {
            values: out,
            len: N.min(MAX_PAYLOAD_SIGNALS),
        }
    }

    /// The values.
    pub fn as_slice(&self) -> &[f64] {
        self.values.get(..self.len).unwrap_or(&[])
    }
}

/// Reads `N` values from `values`, checking the count.
pub(super) fn take<const N: usize>(values: &[f64]) -> Result<[f64; N], EncodeError> {
    values.try_into().map_err(|_| EncodeError::SignalCount {
        expected: N,
        received: values.len(),
    })
}

/// `v` if it is finite.
pub(super) fn non_finite_check(spec: &SignalSpec, v: f64) -> Result<f64, EncodeError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(EncodeError::NonFinite { signal: spec.name })
    }
}

/// An integral value in the signal's raw range.
pub(super) fn int_value(spec: &SignalSpec, v: f64) -> Result<i64, EncodeError> {
    let v = non_finite_check(spec, v)?;
    if libm::trunc(v) != v || v < spec.raw_min as f64 || v > spec.raw_max as f64 {
        return Err(EncodeError::InvalidValue { signal: spec.name });
    }
    Ok(v as i64)
}

/// A flag value: 0 or 1.
pub(super) fn flag_value(spec: &SignalSpec, v: f64) -> Result<bool, EncodeError> {
    int_value(spec, v).map(|raw| raw != 0)
}

/// A value of the signal's table, as its enum.
pub(super) fn choice_value<T>(
    spec: &SignalSpec,
    v: f64,
    from_raw: fn(u8) -> Option<T>,
) -> Result<T, EncodeError> {
    let raw = int_value(spec, v)?;
    u8::try_from(raw)
        .ok()
        .and_then(from_raw)
        .ok_or(EncodeError::InvalidValue { signal: spec.name })
}

/// An unsigned integer value of the signal as `T` (`u8`, `u16`, `u32`).
pub(super) fn uint_value<T: TryFrom<i64>>(spec: &SignalSpec, v: f64) -> Result<T, EncodeError> {
    T::try_from(int_value(spec, v)?).map_err(|_| EncodeError::InvalidValue { signal: spec.name })
}
