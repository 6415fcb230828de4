//! Descriptions of the DBC's signals and frames: what [`frames`](super::frames) fills in from
//! the DBC, and the lookups over every frame.

use super::codec::EncodeError;
use super::frames::FRAMES;

/// One signal of the DBC: position, scaling, range and value table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalSpec {
    /// Name exactly as in the DBC.
    pub name: &'static str,
    /// Intel start bit (least significant bit of the signal).
    pub start_bit: u8,
    /// Width (bits).
    pub bit_len: u8,
    /// Two's-complement raw value.
    pub signed: bool,
    /// Physical value per raw step (the LSB, in `unit`).
    pub factor: f64,
    /// Physical value at raw 0.
    pub offset: f64,
    /// Smallest plausible physical value (DBC minimum).
    pub min: f64,
    /// Largest plausible physical value (DBC maximum).
    pub max: f64,
    /// Raw value of `min`.
    pub raw_min: i64,
    /// Raw value of `max`.
    pub raw_max: i64,
    /// Unit as in the DBC ("" for none).
    pub unit: &'static str,
    /// Value table `(raw, label)` (empty for none).
    pub choices: &'static [(i64, &'static str)],
}

impl SignalSpec {
    const fn mask(&self) -> u64 {
        match 1u64.checked_shl(self.bit_len as u32) {
            Some(bit) => bit.wrapping_sub(1),
            None => u64::MAX,
        }
    }

    /// The raw value of this signal in `word` (the frame as a little-endian `u64`),
    /// sign-extended when the signal is signed.
    pub const fn raw_from_word(&self, word: u64) -> i64 {
        let mask = self.mask();
        let bits = match word.checked_shr(self.start_bit as u32) {
            Some(w) => w & mask,
            None => 0,
        };
        let sign_bit = match 1u64.checked_shl((self.bit_len as u32).saturating_sub(1)) {
            Some(b) => b,
            None => 0,
        };
        if self.signed && bits & sign_bit != 0 {
            (bits | !mask) as i64
        } else {
            bits as i64
        }
    }

    /// `raw` masked to the signal's width and shifted to its position.
    pub const fn raw_to_bits(&self, raw: i64) -> u64 {
        match ((raw as u64) & self.mask()).checked_shl(self.start_bit as u32) {
            Some(b) => b,
            None => 0,
        }
    }

    /// Physical value of `raw`: `raw * factor + offset`.
    pub fn physical(&self, raw: i64) -> f64 {
        raw as f64 * self.factor + self.offset
    }

    /// Whether `raw` lies in the DBC range.
    pub const fn raw_in_range(&self, raw: i64) -> bool {
        raw >= self.raw_min && raw <= self.raw_max
    }

    /// The raw value nearest to `value` after clamping it to the DBC range, and whether it was
    /// clamped. Non-finite values are an error.
    pub fn raw_from_physical(&self, value: f64) -> Result<(i64, bool), EncodeError> {
        if !value.is_finite() {
            return Err(EncodeError::NonFinite { signal: self.name });
        }
        let clamped = clamp(value, self.min, self.max);
        // `as` saturates; the raw clamp guards the last half LSB against rounding.
        let raw = libm::round((clamped - self.offset) / self.factor) as i64;
        Ok((clamp(raw, self.raw_min, self.raw_max), clamped != value))
    }

    /// The label of `raw` in the value table, if any.
    pub fn label(&self, raw: i64) -> Option<&'static str> {
        self.choices
            .iter()
            .find(|(r, _)| *r == raw)
            .map(|(_, label)| *label)
    }

    /// The raw value of `label` in the value table, if any.
    pub fn raw_of_label(&self, label: &str) -> Option<i64> {
        self.choices
            .iter()
            .find(|(_, l)| *l == label)
            .map(|(r, _)| *r)
    }
}

/// One frame of the DBC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSpec {
    /// Name exactly as in the DBC.
    pub name: &'static str,
    /// 11-bit CAN ID, which is also the E2E data ID.
    pub id: u16,
    /// Data length code (always [`DLC`](super::DLC)).
    pub dlc: u8,
    /// `GenMsgCycleTime` (ms); 0 for event frames.
    pub cycle_time_ms: u16,
    /// Sending node, as in the DBC.
    pub sender: &'static str,
    /// All signals, CRC and alive counter first, in bit order.
    pub signals: &'static [SignalSpec],
}

impl FrameSpec {
    /// The payload signals: all but the CRC and the alive counter.
    pub fn payload(&self) -> &'static [SignalSpec] {
        self.signals.get(2..).unwrap_or(&[])
    }

    /// The signal called `name`.
    pub fn signal(&self, name: &str) -> Option<&'static SignalSpec> {
        self.signals.iter().find(|s| s.name == name)
    }
}

/// `value` limited to `lo..=hi` (`lo <= hi`); unlike `clamp` of the standard library, it cannot
/// panic.
fn clamp<T: PartialOrd>(value: T, lo: T, hi: T) -> T {
    if value < lo {
        lo
    } else if value > hi {
        hi
    } else {
        value
    }
}

/// The description of the frame with CAN ID `id`.
pub fn frame_spec(id: u32) -> Option<&'static FrameSpec> {
    FRAMES.iter().copied().find(|f| u32::from(f.id) == id)
}

/// The description of the frame called `name` (as in the DBC).
pub fn frame_spec_by_name(name: &str) -> Option<&'static FrameSpec> {
    FRAMES.iter().copied().find(|f| f.name == name)
}
