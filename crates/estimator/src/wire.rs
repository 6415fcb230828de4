//! The CAN wire contract: frame layouts, their codec and the end-to-end (E2E) protection
//! (DESIGN.md section 7).
//!
//! The contract is the DBC file `python/orthosis/data/orthosis.dbc`; every constant here (IDs,
//! DLC, bit positions, factors, offsets, ranges, cycle times, value tables) is checked against it
//! by `tests/wire.rs`, so the two cannot drift apart.
//!
//! Classic CAN, 11-bit identifiers, DLC 8, Intel (little-endian) byte order: a signal starting at
//! bit `b` with `n` bits occupies bits `b .. b + n` of the frame read as one little-endian `u64`.
//! Physical value = `raw * factor + offset`.
//!
//! | ID | frame | sender | cycle |
//! |---|---|---|---|
//! | 0x010 | [`EStop`] | HMI | event |
//! | 0x020 | [`KneeTorqueCommand`] | estimator | 1 ms |
//! | 0x030 | [`TorqueLimitRequest`] | HMI | event |
//! | 0x040 | [`ReEnableRequest`] | HMI | event |
//! | 0x080 | [`DriveFeedback`] | drive | 1 ms |
//! | 0x100 | [`JointEncoder`] | encoders | 1 ms |
//! | 0x110 | [`Insole`] | insole | 1 ms |
//! | 0x200 | [`EstimatorStatus`] | estimator | 10 ms |
//!
//! ## E2E header (every frame)
//! * byte 0: CRC-8/SAE-J1850 ([`crc8_sae_j1850`]: poly 0x1D, init 0xFF, xorout 0xFF, check value
//!   0x4B) over the data ID's low byte, its high byte, then bytes 1..7; the data ID is the CAN ID;
//! * byte 1, bits 0-3: the alive counter 0..14 ([`AliveCounter`]; 15 is invalid), +1 per frame
//!   sent, wrapping 14 -> 0; bits 4-7 carry a status or mode of the frame.
//!
//! [`protect`] writes the header, [`E2eState::check`] verifies it on the receiving side and
//! detects corruption (CRC), masquerade and misrouting (the data ID enters the CRC), repetition,
//! loss (and how many frames were lost) and wrong sequence. Timeouts (delay, silence) are the
//! supervisor's job: it keeps the time of each accepted frame.
//!
//! ## Codec
//! Each frame is a struct of physical values (SI: rad, N, N m) implementing [`WireFrame`]:
//! `encode` clamps each physical value to the DBC range and reports the clamping in
//! [`Encoded`], rejecting non-finite values; `decode` rejects a wrong ID, a DLC or length other
//! than 8, and any raw value outside the DBC range or outside a value table. [`decode_any`]
//! dispatches on the ID and never panics, whatever the ID and the bytes. Decoding does not check
//! the E2E header: run [`E2eState::check`] first and use a frame only when both pass.
//!
//! Nothing here allocates or panics.

use core::fmt;

/// Version of this wire contract, sent in [`EstimatorStatus::protocol_version`].
pub const PROTOCOL_VERSION: u8 = 2;
/// Data length code of every frame (bytes).
pub const DLC: u8 = 8;
/// Length of every frame's data (bytes).
pub const FRAME_LEN: usize = 8;
/// Largest number of payload signals (not counting the CRC and the alive counter) in a frame.
pub const MAX_PAYLOAD_SIGNALS: usize = 6;
/// Nominal bit rate of the bus (bit/s).
pub const BIT_RATE_BPS: u32 = 1_000_000;

/// ID of [`EStop`] (highest priority).
pub const ESTOP_ID: u16 = 0x010;
/// ID of [`KneeTorqueCommand`].
pub const KNEE_TORQUE_COMMAND_ID: u16 = 0x020;
/// ID of [`TorqueLimitRequest`].
pub const TORQUE_LIMIT_REQUEST_ID: u16 = 0x030;
/// ID of [`ReEnableRequest`].
pub const RE_ENABLE_REQUEST_ID: u16 = 0x040;
/// ID of [`DriveFeedback`].
pub const DRIVE_FEEDBACK_ID: u16 = 0x080;
/// ID of [`JointEncoder`].
pub const JOINT_ENCODER_ID: u16 = 0x100;
/// ID of [`Insole`].
pub const INSOLE_ID: u16 = 0x110;
/// ID of [`EstimatorStatus`] (lowest priority).
pub const ESTIMATOR_STATUS_ID: u16 = 0x200;

/// The key a [`ReEnableRequest`] must carry in bytes 2..5 (ASCII "RENA", little-endian).
pub const RE_ENABLE_KEY: u32 = 0x414E_4552;

// ---------------------------------------------------------------------------------------------
// CRC-8/SAE-J1850
// ---------------------------------------------------------------------------------------------

/// Generator polynomial of CRC-8/SAE-J1850 (x^8 + x^4 + x^3 + x^2 + 1, MSB first).
pub const CRC8_POLY: u8 = 0x1D;
/// Initial register value of CRC-8/SAE-J1850.
pub const CRC8_INIT: u8 = 0xFF;
/// Final XOR of CRC-8/SAE-J1850.
pub const CRC8_XOROUT: u8 = 0xFF;
/// CRC-8/SAE-J1850 of the ASCII bytes "123456789" (the catalogue's check value).
pub const CRC8_CHECK: u8 = 0x4B;

/// Byte-wise lookup table of the polynomial, built at compile time.
static CRC8_TABLE: [u8; 256] = crc8_table();

// Evaluated by the compiler only: an out-of-bounds index here is a compile error, not a panic.
#[allow(clippy::indexing_slicing)]
const fn crc8_table() -> [u8; 256] {
    let mut table = [0u8; 256];
    let mut byte = 0usize;
    while byte < 256 {
        let mut reg = byte as u8;
        let mut bit = 0;
        while bit < 8 {
            reg = if reg & 0x80 != 0 {
                (reg << 1) ^ CRC8_POLY
            } else {
                reg << 1
            };
            bit += 1;
        }
        table[byte] = reg;
        byte += 1;
    }
    table
}

#[inline]
fn crc8_step(reg: u8, byte: u8) -> u8 {
    // The index is a u8, always inside the 256-entry table.
    CRC8_TABLE
        .get(usize::from(reg ^ byte))
        .copied()
        .unwrap_or(0)
}

/// CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, no reflection, xorout 0xFF) of `data`.
///
/// `crc8_sae_j1850(b"123456789") == 0x4B` ([`CRC8_CHECK`]).
pub fn crc8_sae_j1850(data: &[u8]) -> u8 {
    data.iter().fold(CRC8_INIT, |reg, &b| crc8_step(reg, b)) ^ CRC8_XOROUT
}

/// The E2E CRC of a frame: CRC-8/SAE-J1850 over the data ID's low byte, its high byte, then
/// bytes 1..7 of `frame` (byte 0, the CRC itself, is not covered).
pub fn e2e_crc(data_id: u16, frame: &[u8; FRAME_LEN]) -> u8 {
    let [lo, hi] = data_id.to_le_bytes();
    let [_, rest @ ..] = frame;
    let reg = crc8_step(crc8_step(CRC8_INIT, lo), hi);
    rest.iter().fold(reg, |r, &b| crc8_step(r, b)) ^ CRC8_XOROUT
}

// ---------------------------------------------------------------------------------------------
// Alive counter and E2E protection
// ---------------------------------------------------------------------------------------------

/// The E2E alive counter, 0..=14 (15 is reserved as invalid); validated at construction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
pub struct AliveCounter(u8);

impl AliveCounter {
    /// Largest valid counter value.
    pub const MAX: u8 = 14;
    /// Number of distinct counter values (the counter runs modulo this).
    pub const MODULUS: u8 = 15;
    /// The reserved, invalid raw value.
    pub const INVALID: u8 = 15;
    /// Counter value 0.
    pub const ZERO: AliveCounter = AliveCounter(0);

    /// `Some` for `raw` in 0..=14, `None` otherwise.
    pub const fn new(raw: u8) -> Option<Self> {
        if raw <= Self::MAX {
            Some(Self(raw))
        } else {
            None
        }
    }

    /// The raw value, 0..=14.
    pub const fn get(self) -> u8 {
        self.0
    }

    /// The next value, wrapping 14 -> 0.
    pub const fn next(self) -> Self {
        if self.0 >= Self::MAX {
            Self(0)
        } else {
            Self(self.0 + 1)
        }
    }

    /// Steps from `earlier` to `self` modulo 15 (0 = same value, 1 = the next one).
    pub const fn delta_from(self, earlier: Self) -> u8 {
        (self.0 + Self::MODULUS - earlier.0) % Self::MODULUS
    }
}

/// Writes the E2E header into `frame`: the alive counter into the low nibble of byte 1 (the high
/// nibble is kept), then the CRC over `data_id` and bytes 1..7 into byte 0.
pub fn protect(data_id: u16, counter: AliveCounter, frame: &mut [u8; FRAME_LEN]) {
    let [_, status, ..] = frame;
    *status = (*status & 0xF0) | counter.get();
    let crc = e2e_crc(data_id, frame);
    let [crc_byte, ..] = frame;
    *crc_byte = crc;
}

/// Why a received frame failed its E2E check. A frame that fails is not to be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum E2eError {
    /// The data is not [`FRAME_LEN`] bytes long.
    Length {
        /// Received length (bytes).
        len: usize,
    },
    /// The CRC does not match: corruption, or a frame protected for another data ID
    /// (masquerade, misrouting).
    Crc {
        /// CRC computed by the receiver.
        computed: u8,
        /// CRC carried in byte 0.
        received: u8,
    },
    /// The alive counter is the reserved value 15.
    InvalidCounter,
    /// The same counter as the last accepted frame: a repeated frame.
    Repeated {
        /// The repeated counter.
        counter: u8,
    },
    /// The counter jumped further than the receiver tolerates, or backwards (reordering,
    /// insertion, or a sender that restarted).
    WrongSequence {
        /// Steps from the last accepted counter, modulo 15.
        delta: u8,
    },
}

impl fmt::Display for E2eError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Length { len } => write!(f, "E2E: frame length {len}, expected {FRAME_LEN}"),
            Self::Crc { computed, received } => write!(
                f,
                "E2E: CRC mismatch (computed 0x{computed:02X}, received 0x{received:02X})"
            ),
            Self::InvalidCounter => write!(f, "E2E: alive counter 15 is invalid"),
            Self::Repeated { counter } => write!(f, "E2E: repeated alive counter {counter}"),
            Self::WrongSequence { delta } => {
                write!(
                    f,
                    "E2E: wrong sequence (counter advanced by {delta} modulo 15)"
                )
            }
        }
    }
}

/// How an accepted frame relates to the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum E2eStatus {
    /// First frame after construction or [`E2eState::reset`].
    Initial,
    /// The next counter: nothing lost.
    Ok,
    /// Some frames were lost in between (see [`E2eOk::lost`]).
    OkSomeLost,
    /// The receiver re-synchronised after a wrong sequence: this frame follows the one that was
    /// rejected as out of sequence, so the sender's counter jumped (the number lost is unknown).
    Resync,
}

/// Result of a passed E2E check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct E2eOk {
    /// The frame's alive counter.
    pub counter: AliveCounter,
    /// Frames lost since the last accepted one (0 unless [`E2eStatus::OkSomeLost`]).
    pub lost: u8,
    /// Relation to the previous accepted frame.
    pub status: E2eStatus,
}

/// Running totals of one receiver's checks (each wraps at `u32::MAX`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct E2eStats {
    /// Frames that passed.
    pub accepted: u32,
    /// Frames reported lost by counter jumps.
    pub lost: u32,
    /// Rejected for a wrong length.
    pub length: u32,
    /// Rejected for a CRC mismatch.
    pub crc: u32,
    /// Rejected for the invalid counter 15.
    pub invalid_counter: u32,
    /// Rejected as repeated.
    pub repeated: u32,
    /// Rejected as out of sequence.
    pub wrong_sequence: u32,
}

impl E2eStats {
    /// All rejected frames.
    pub const fn rejected(&self) -> u32 {
        self.length
            .wrapping_add(self.crc)
            .wrapping_add(self.invalid_counter)
            .wrapping_add(self.repeated)
            .wrapping_add(self.wrong_sequence)
    }
}

/// The receiving side of the E2E protection of one data ID (keep one per received frame).
///
/// Sequence rules, with `delta` = steps of the counter from the last accepted frame, modulo 15:
/// `0` is a repetition; `1` is the next frame; `2..=max_delta` means `delta - 1` frames were
/// lost (accepted, [`E2eStatus::OkSomeLost`]); anything else is a wrong sequence (rejected). After
/// a wrong sequence the rejected counter is remembered: if the next frame directly follows it the
/// receiver re-synchronises on it ([`E2eStatus::Resync`], accepted), so a sender that jumped costs
/// one frame while a single late (reordered) frame does not disturb the sequence.
///
/// A silence longer than 15 frames is ambiguous modulo 15: the supervisor detects it by its
/// timeout and should call [`E2eState::reset`] so the next frame is taken as initial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct E2eState {
    max_delta: u8,
    last: Option<AliveCounter>,
    candidate: Option<AliveCounter>,
    stats: E2eStats,
}

impl Default for E2eState {
    fn default() -> Self {
        Self {
            max_delta: Self::DEFAULT_MAX_DELTA,
            last: None,
            candidate: None,
            stats: E2eStats::default(),
        }
    }
}

impl E2eState {
    /// Default largest accepted counter step (up to 6 frames lost in a row are accepted).
    pub const DEFAULT_MAX_DELTA: u8 = 7;

    /// A receiver accepting counter steps `1..=max_delta`; `None` unless `1 <= max_delta <= 14`.
    pub const fn new(max_delta: u8) -> Option<Self> {
        if max_delta >= 1 && max_delta <= AliveCounter::MAX {
            Some(Self {
                max_delta,
                last: None,
                candidate: None,
                stats: E2eStats {
                    accepted: 0,
                    lost: 0,
                    length: 0,
                    crc: 0,
                    invalid_counter: 0,
                    repeated: 0,
                    wrong_sequence: 0,
                },
            })
        } else {
            None
        }
    }

    /// Largest accepted counter step.
    pub const fn max_delta(&self) -> u8 {
        self.max_delta
    }

    /// Counter of the last accepted frame (`None` before the first or after a reset).
    pub const fn last_counter(&self) -> Option<AliveCounter> {
        self.last
    }

    /// Running totals.
    pub const fn stats(&self) -> &E2eStats {
        &self.stats
    }

    /// Forgets the sequence (not the totals): the next valid frame is accepted as initial.
    pub fn reset(&mut self) {
        self.last = None;
        self.candidate = None;
    }

    /// Checks a received frame's E2E header against `data_id` (the ID the receiver expects,
    /// normally the CAN ID it was received with) and updates the sequence.
    ///
    /// A rejected frame leaves the sequence as it was (except for remembering a wrong-sequence
    /// counter for re-synchronisation).
    pub fn check(&mut self, data_id: u16, data: &[u8]) -> Result<E2eOk, E2eError> {
        let result = self.check_inner(data_id, data);
        let s = &mut self.stats;
        match &result {
            Ok(ok) => {
                s.accepted = s.accepted.wrapping_add(1);
                s.lost = s.lost.wrapping_add(u32::from(ok.lost));
            }
            Err(E2eError::Length { .. }) => s.length = s.length.wrapping_add(1),
            Err(E2eError::Crc { .. }) => s.crc = s.crc.wrapping_add(1),
            Err(E2eError::InvalidCounter) => {
                s.invalid_counter = s.invalid_counter.wrapping_add(1);
            }
            Err(E2eError::Repeated { .. }) => s.repeated = s.repeated.wrapping_add(1),
            Err(E2eError::WrongSequence { .. }) => {
                s.wrong_sequence = s.wrong_sequence.wrapping_add(1);
            }
        }
        result
    }

    fn check_inner(&mut self, data_id: u16, data: &[u8]) -> Result<E2eOk, E2eError> {
        let frame: &[u8; FRAME_LEN] = data
            .try_into()
            .map_err(|_| E2eError::Length { len: data.len() })?;
        let [received, status, ..] = *frame;
        let computed = e2e_crc(data_id, frame);
        if computed != received {
            return Err(E2eError::Crc { computed, received });
        }
        let counter = AliveCounter::new(status & 0x0F).ok_or(E2eError::InvalidCounter)?;
        let Some(last) = self.last else {
            self.last = Some(counter);
            self.candidate = None;
            return Ok(E2eOk {
                counter,
                lost: 0,
                status: E2eStatus::Initial,
            });
        };
        let delta = counter.delta_from(last);
        if delta == 0 {
            return Err(E2eError::Repeated {
                counter: counter.get(),
            });
        }
        if delta <= self.max_delta {
            self.last = Some(counter);
            self.candidate = None;
            let lost = delta - 1;
            return Ok(E2eOk {
                counter,
                lost,
                status: if lost == 0 {
                    E2eStatus::Ok
                } else {
                    E2eStatus::OkSomeLost
                },
            });
        }
        if self.candidate.map(AliveCounter::next) == Some(counter) {
            self.last = Some(counter);
            self.candidate = None;
            return Ok(E2eOk {
                counter,
                lost: 0,
                status: E2eStatus::Resync,
            });
        }
        self.candidate = Some(counter);
        Err(E2eError::WrongSequence { delta })
    }
}

// ---------------------------------------------------------------------------------------------
// Signal and frame descriptions (mirrors of the DBC)
// ---------------------------------------------------------------------------------------------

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
        let clamped = if value < self.min {
            self.min
        } else if value > self.max {
            self.max
        } else {
            value
        };
        // `as` saturates; the raw clamp guards the last half LSB against rounding.
        let raw = libm::round((clamped - self.offset) / self.factor) as i64;
        let raw = if raw < self.raw_min {
            self.raw_min
        } else if raw > self.raw_max {
            self.raw_max
        } else {
            raw
        };
        Ok((raw, clamped != value))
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
    /// Data length code (always [`DLC`]).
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

/// Spec of an unsigned integer signal with factor 1, offset 0.
const fn int_signal(
    name: &'static str,
    start_bit: u8,
    bit_len: u8,
    min: i64,
    max: i64,
    choices: &'static [(i64, &'static str)],
) -> SignalSpec {
    SignalSpec {
        name,
        start_bit,
        bit_len,
        signed: false,
        factor: 1.0,
        offset: 0.0,
        min: min as f64,
        max: max as f64,
        raw_min: min,
        raw_max: max,
        unit: "",
        choices,
    }
}

/// Spec of a scaled signal; `raw_min`/`raw_max` are given so that the range is exact on the grid.
#[allow(clippy::too_many_arguments)]
const fn scaled_signal(
    name: &'static str,
    start_bit: u8,
    bit_len: u8,
    signed: bool,
    factor: f64,
    offset: f64,
    (min, max): (f64, f64),
    (raw_min, raw_max): (i64, i64),
    unit: &'static str,
) -> SignalSpec {
    SignalSpec {
        name,
        start_bit,
        bit_len,
        signed,
        factor,
        offset,
        min,
        max,
        raw_min,
        raw_max,
        unit,
        choices: &[],
    }
}

/// Byte 0 of every frame: the E2E CRC.
pub const CRC_SIGNAL: SignalSpec = int_signal("CRC", 0, 8, 0, 255, &[]);
/// Byte 1 bits 0-3 of every frame: the E2E alive counter.
pub const ALIVE_COUNTER_SIGNAL: SignalSpec = int_signal("AliveCounter", 8, 4, 0, 14, &[]);

// ---------------------------------------------------------------------------------------------
// Value tables
// ---------------------------------------------------------------------------------------------

macro_rules! wire_enum {
    (
        $(#[$meta:meta])*
        $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $raw:literal => $label:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[repr(u8)]
        pub enum $name {
            $( $(#[$vmeta])* $variant = $raw ),+
        }

        impl $name {
            /// The DBC value table: `(raw, label)` in raw order.
            pub const CHOICES: &'static [(i64, &'static str)] = &[$( ($raw, $label) ),+];

            /// The variant of `raw`, `None` if it is not in the table.
            pub const fn from_raw(raw: u8) -> Option<Self> {
                match raw {
                    $( $raw => Some(Self::$variant), )+
                    _ => None,
                }
            }

            /// The raw value.
            pub const fn raw(self) -> u8 {
                self as u8
            }

            /// The DBC label.
            pub const fn label(self) -> &'static str {
                match self {
                    $( Self::$variant => $label ),+
                }
            }
        }
    };
}

wire_enum! {
    /// Mode of a [`KneeTorqueCommand`]; the drive follows the setpoint in `Assist`, `Degraded` and
    /// `ZeroTorque` (the safe-stop ramp to zero) and holds zero torque in `Off`.
    CommandMode {
        /// Not assisting (start-up, standby): the drive holds zero torque.
        Off = 0 => "OFF",
        /// Normal assistance.
        Assist = 1 => "ASSIST",
        /// An input is invalid: assistance ramps down.
        Degraded = 2 => "DEGRADED",
        /// Safe stop: the command ramps to zero and stays there until re-enabled.
        ZeroTorque = 3 => "ZERO_TORQUE",
    }
}

wire_enum! {
    /// Fault code of a [`KneeTorqueCommand`] and an [`EstimatorStatus`].
    FaultCode {
        /// No fault.
        None = 0 => "NONE",
        /// Encoder frames stopped arriving.
        EncoderTimeout = 1 => "ENCODER_TIMEOUT",
        /// Insole frames stopped arriving.
        InsoleTimeout = 2 => "INSOLE_TIMEOUT",
        /// Encoder frames fail their checks or report a sensor fault.
        EncoderInvalid = 3 => "ENCODER_INVALID",
        /// Insole frames fail their checks or report a sensor fault.
        InsoleInvalid = 4 => "INSOLE_INVALID",
        /// Inputs contradict each other (cross-signal plausibility).
        ImplausibleInput = 5 => "IMPLAUSIBLE_INPUT",
        /// A non-finite value in the estimator.
        NonFinite = 6 => "NON_FINITE",
        /// The observer diverged (physical gates).
        Divergence = 7 => "DIVERGENCE",
        /// The per-cycle core call overran its budget repeatedly.
        Overrun = 8 => "OVERRUN",
        /// An e-stop was received.
        Estop = 9 => "ESTOP",
        /// Drive feedback stopped arriving.
        DriveTimeout = 10 => "DRIVE_TIMEOUT",
        /// The drive reports a fault.
        DriveFault = 11 => "DRIVE_FAULT",
        /// The self-check before a re-enable failed.
        SelfCheckFailed = 12 => "SELF_CHECK_FAILED",
        /// Any other internal error.
        Internal = 13 => "INTERNAL",
    }
}

wire_enum! {
    /// Estimator a [`KneeTorqueCommand`] setpoint was computed from.
    TorqueSource {
        /// Inverse dynamics.
        Id = 0 => "ID",
        /// Ground reaction forces.
        Grf = 1 => "GRF",
        /// The observer.
        Obs = 2 => "OBS",
        /// None (no assistance).
        None = 3 => "NONE",
    }
}

wire_enum! {
    /// State of the drive in a [`DriveFeedback`].
    DriveState {
        /// Power stage off.
        Disabled = 0 => "DISABLED",
        /// Following the command.
        Enabled = 1 => "ENABLED",
        /// The command timed out: ramping to zero.
        Watchdog = 2 => "WATCHDOG",
        /// Drive fault.
        Fault = 3 => "FAULT",
    }
}

wire_enum! {
    /// Supervisor state in an [`EstimatorStatus`].
    EstimatorState {
        /// Starting.
        Init = 0 => "INIT",
        /// Measuring the seated pose.
        Calibrating = 1 => "CALIBRATING",
        /// Ready, not assisting.
        Standby = 2 => "STANDBY",
        /// Assisting.
        Assist = 3 => "ASSIST",
        /// Assistance ramping down on an invalid input.
        Degraded = 4 => "DEGRADED",
        /// Latched safe stop.
        SafeStop = 5 => "SAFE_STOP",
    }
}

wire_enum! {
    /// Who raised an [`EStop`].
    EStopSource {
        /// The wearer's or operator's button.
        Button = 0 => "BUTTON",
        /// The drive.
        Drive = 1 => "DRIVE",
        /// An external supervisor.
        Supervisor = 2 => "SUPERVISOR",
        /// A test.
        Test = 3 => "TEST",
    }
}

// ---------------------------------------------------------------------------------------------
// Errors and the encoded result
// ---------------------------------------------------------------------------------------------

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

// ---------------------------------------------------------------------------------------------
// Bit-level reader and writer
// ---------------------------------------------------------------------------------------------

struct Writer {
    word: u64,
    saturated: u8,
    first_saturated: Option<&'static str>,
}

impl Writer {
    const fn new() -> Self {
        Self {
            word: 0,
            saturated: 0,
            first_saturated: None,
        }
    }

    fn raw(&mut self, spec: &SignalSpec, raw: i64) {
        self.word |= spec.raw_to_bits(raw);
    }

    fn physical(&mut self, spec: &SignalSpec, value: f64) -> Result<(), EncodeError> {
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

    fn flag(&mut self, spec: &SignalSpec, value: bool) {
        self.raw(spec, i64::from(value));
    }

    fn finish(self, id: u16, counter: AliveCounter) -> Encoded {
        let mut data = self.word.to_le_bytes();
        protect(id, counter, &mut data);
        Encoded {
            data,
            saturated: self.saturated,
            first_saturated: self.first_saturated,
        }
    }
}

struct Reader {
    word: u64,
}

impl Reader {
    /// Checks ID, DLC and length, and the alive counter's range.
    fn open(expected: u16, id: u32, dlc: u8, data: &[u8]) -> Result<Self, DecodeError> {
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

    fn int(&self, spec: &SignalSpec) -> Result<i64, DecodeError> {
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

    fn physical(&self, spec: &SignalSpec) -> Result<f64, DecodeError> {
        self.int(spec).map(|raw| spec.physical(raw))
    }

    fn flag(&self, spec: &SignalSpec) -> Result<bool, DecodeError> {
        self.int(spec).map(|raw| raw != 0)
    }

    fn choice<T>(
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

    fn u8(&self, spec: &SignalSpec) -> Result<u8, DecodeError> {
        let raw = self.int(spec)?;
        u8::try_from(raw).map_err(|_| DecodeError::OutOfRange {
            signal: spec.name,
            raw,
        })
    }

    fn u16(&self, spec: &SignalSpec) -> Result<u16, DecodeError> {
        let raw = self.int(spec)?;
        u16::try_from(raw).map_err(|_| DecodeError::OutOfRange {
            signal: spec.name,
            raw,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Generic physical-value bridge (for bindings and tools)
// ---------------------------------------------------------------------------------------------

/// The payload signal values of a frame in [`FrameSpec::payload`] order, as `f64` (physical
/// values for scaled signals; raw values for flags, tables and counters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignalValues {
    values: [f64; MAX_PAYLOAD_SIGNALS],
    len: usize,
}

impl SignalValues {
    fn from_array<const N: usize>(values: [f64; N]) -> Self {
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
fn take<const N: usize>(values: &[f64]) -> Result<[f64; N], EncodeError> {
    values.try_into().map_err(|_| EncodeError::SignalCount {
        expected: N,
        received: values.len(),
    })
}

fn non_finite_check(spec: &SignalSpec, v: f64) -> Result<f64, EncodeError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(EncodeError::NonFinite { signal: spec.name })
    }
}

/// An integral value in the signal's raw range.
fn int_value(spec: &SignalSpec, v: f64) -> Result<i64, EncodeError> {
    let v = non_finite_check(spec, v)?;
    if libm::trunc(v) != v || v < spec.raw_min as f64 || v > spec.raw_max as f64 {
        return Err(EncodeError::InvalidValue { signal: spec.name });
    }
    Ok(v as i64)
}

fn flag_value(spec: &SignalSpec, v: f64) -> Result<bool, EncodeError> {
    int_value(spec, v).map(|raw| raw != 0)
}

fn choice_value<T>(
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

fn u8_value(spec: &SignalSpec, v: f64) -> Result<u8, EncodeError> {
    u8::try_from(int_value(spec, v)?).map_err(|_| EncodeError::InvalidValue { signal: spec.name })
}

fn u16_value(spec: &SignalSpec, v: f64) -> Result<u16, EncodeError> {
    u16::try_from(int_value(spec, v)?).map_err(|_| EncodeError::InvalidValue { signal: spec.name })
}

// ---------------------------------------------------------------------------------------------
// Frames
// ---------------------------------------------------------------------------------------------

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

macro_rules! impl_wire_frame {
    ($ty:ident) => {
        impl WireFrame for $ty {
            const SPEC: &'static FrameSpec = &$ty::FRAME;

            fn encode(&self, counter: AliveCounter) -> Result<Encoded, EncodeError> {
                let mut w = Writer::new();
                self.write(&mut w)?;
                Ok(w.finish($ty::ID, counter))
            }

            fn decode(id: u32, dlc: u8, data: &[u8]) -> Result<Self, DecodeError> {
                let r = Reader::open($ty::ID, id, dlc, data)?;
                Self::read(&r)
            }
        }
    };
}

/// Emergency stop (ID 0x010, event): the estimator goes to safe stop at once, latched until a
/// [`ReEnableRequest`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EStop {
    /// Who raised it.
    pub source: EStopSource,
}

impl EStop {
    /// CAN ID.
    pub const ID: u16 = ESTOP_ID;
    /// Byte 1 bits 4-7.
    pub const SOURCE: SignalSpec = int_signal("EStopSource", 12, 4, 0, 3, EStopSource::CHOICES);
    /// The frame's description.
    pub const FRAME: FrameSpec = FrameSpec {
        name: "EStop",
        id: Self::ID,
        dlc: DLC,
        cycle_time_ms: 0,
        sender: "HMI",
        signals: &[CRC_SIGNAL, ALIVE_COUNTER_SIGNAL, Self::SOURCE],
    };

    fn write(&self, w: &mut Writer) -> Result<(), EncodeError> {
        w.raw(&Self::SOURCE, i64::from(self.source.raw()));
        Ok(())
    }

    fn read(r: &Reader) -> Result<Self, DecodeError> {
        Ok(Self {
            source: r.choice(&Self::SOURCE, EStopSource::from_raw)?,
        })
    }

    fn values(&self) -> SignalValues {
        SignalValues::from_array([f64::from(self.source.raw())])
    }

    fn from_values(values: &[f64]) -> Result<Self, EncodeError> {
        let [source] = take(values)?;
        Ok(Self {
            source: choice_value(&Self::SOURCE, source, EStopSource::from_raw)?,
        })
    }
}
impl_wire_frame!(EStop);

/// Knee-torque command of the estimator to the drive (ID 0x020, every 1 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneeTorqueCommand {
    /// Command mode (byte 1 bits 4-7).
    pub mode: CommandMode,
    /// Motor knee torque setpoint (N m), > 0 extends the knee; LSB 0.01 N m, +-300 N m.
    pub setpoint_nm: f64,
    /// Magnitude limit in force (N m); LSB 0.01 N m, 0..300 N m.
    pub torque_limit_nm: f64,
    /// Active fault.
    pub fault: FaultCode,
    /// Estimator the setpoint comes from.
    pub source: TorqueSource,
}

impl KneeTorqueCommand {
    /// CAN ID.
    pub const ID: u16 = KNEE_TORQUE_COMMAND_ID;
    /// Byte 1 bits 4-7.
    pub const MODE: SignalSpec = int_signal("Mode", 12, 4, 0, 3, CommandMode::CHOICES);
    /// Bytes 2-3, signed.
    pub const SETPOINT: SignalSpec = scaled_signal(
        "KneeTorqueSetpoint",
        16,
        16,
        true,
        0.01,
        0.0,
        (-300.0, 300.0),
        (-30_000, 30_000),
        "Nm",
    );
    /// Bytes 4-5.
    pub const LIMIT: SignalSpec = scaled_signal(
        "TorqueLimit",
        32,
        16,
        false,
        0.01,
        0.0,
        (0.0, 300.0),
        (0, 30_000),
        "Nm",
    );
    /// Byte 6.
    pub const FAULT: SignalSpec = int_signal("FaultCode", 48, 8, 0, 13, FaultCode::CHOICES);
    /// Byte 7 bits 0-3.
    pub const SOURCE: SignalSpec = int_signal("TorqueSource", 56, 4, 0, 3, TorqueSource::CHOICES);
    /// The frame's description.
    pub const FRAME: FrameSpec = FrameSpec {
        name: "KneeTorqueCommand",
        id: Self::ID,
        dlc: DLC,
        cycle_time_ms: 1,
        sender: "ESTIMATOR",
        signals: &[
            CRC_SIGNAL,
            ALIVE_COUNTER_SIGNAL,
            Self::MODE,
            Self::SETPOINT,
            Self::LIMIT,
            Self::FAULT,
            Self::SOURCE,
        ],
    };

    fn write(&self, w: &mut Writer) -> Result<(), EncodeError> {
        w.raw(&Self::MODE, i64::from(self.mode.raw()));
        w.physical(&Self::SETPOINT, self.setpoint_nm)?;
        w.physical(&Self::LIMIT, self.torque_limit_nm)?;
        w.raw(&Self::FAULT, i64::from(self.fault.raw()));
        w.raw(&Self::SOURCE, i64::from(self.source.raw()));
        Ok(())
    }

    fn read(r: &Reader) -> Result<Self, DecodeError> {
        Ok(Self {
            mode: r.choice(&Self::MODE, CommandMode::from_raw)?,
            setpoint_nm: r.physical(&Self::SETPOINT)?,
            torque_limit_nm: r.physical(&Self::LIMIT)?,
            fault: r.choice(&Self::FAULT, FaultCode::from_raw)?,
            source: r.choice(&Self::SOURCE, TorqueSource::from_raw)?,
        })
    }

    fn values(&self) -> SignalValues {
        SignalValues::from_array([
            f64::from(self.mode.raw()),
            self.setpoint_nm,
            self.torque_limit_nm,
            f64::from(self.fault.raw()),
            f64::from(self.source.raw()),
        ])
    }

    fn from_values(values: &[f64]) -> Result<Self, EncodeError> {
        let [mode, setpoint, limit, fault, source] = take(values)?;
        Ok(Self {
            mode: choice_value(&Self::MODE, mode, CommandMode::from_raw)?,
            setpoint_nm: non_finite_check(&Self::SETPOINT, setpoint)?,
            torque_limit_nm: non_finite_check(&Self::LIMIT, limit)?,
            fault: choice_value(&Self::FAULT, fault, FaultCode::from_raw)?,
            source: choice_value(&Self::SOURCE, source, TorqueSource::from_raw)?,
        })
    }
}
impl_wire_frame!(KneeTorqueCommand);

/// Event: lower the active torque limit (ID 0x030). A request above the hard limit has no
/// effect: the bus can only lower the limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueLimitRequest {
    /// Requested magnitude limit (N m); LSB 0.01 N m, 0..300 N m.
    pub torque_limit_nm: f64,
}

impl TorqueLimitRequest {
    /// CAN ID.
    pub const ID: u16 = TORQUE_LIMIT_REQUEST_ID;
    /// Bytes 2-3.
    pub const LIMIT: SignalSpec = scaled_signal(
        "TorqueLimitRequested",
        16,
        16,
        false,
        0.01,
        0.0,
        (0.0, 300.0),
        (0, 30_000),
        "Nm",
    );
    /// The frame's description.
    pub const FRAME: FrameSpec = FrameSpec {
        name: "TorqueLimitRequest",
        id: Self::ID,
        dlc: DLC,
        cycle_time_ms: 0,
        sender: "HMI",
        signals: &[CRC_SIGNAL, ALIVE_COUNTER_SIGNAL, Self::LIMIT],
    };

    fn write(&self, w: &mut Writer) -> Result<(), EncodeError> {
        w.physical(&Self::LIMIT, self.torque_limit_nm)
    }

    fn read(r: &Reader) -> Result<Self, DecodeError> {
        Ok(Self {
            torque_limit_nm: r.physical(&Self::LIMIT)?,
        })
    }

    fn values(&self) -> SignalValues {
        SignalValues::from_array([self.torque_limit_nm])
    }

    fn from_values(values: &[f64]) -> Result<Self, EncodeError> {
        let [limit] = take(values)?;
        Ok(Self {
            torque_limit_nm: non_finite_check(&Self::LIMIT, limit)?,
        })
    }
}
impl_wire_frame!(TorqueLimitRequest);

/// Event: re-enable after a latched safe stop (ID 0x040). Carries the fixed key
/// [`RE_ENABLE_KEY`] (checked on decode, written on encode) and a request number that the
/// estimator echoes in [`EstimatorStatus::re_enable_ack`] when it accepts the request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReEnableRequest {
    /// Request number chosen by the sender.
    pub request_id: u8,
}

impl ReEnableRequest {
    /// CAN ID.
    pub const ID: u16 = RE_ENABLE_REQUEST_ID;
    /// Bytes 2-5: the key (its DBC range is the one valid value).
    pub const KEY: SignalSpec = int_signal(
        "ReEnableKey",
        16,
        32,
        RE_ENABLE_KEY as i64,
        RE_ENABLE_KEY as i64,
        &[],
    );
    /// Byte 6.
    pub const REQUEST_ID: SignalSpec = int_signal("ReEnableRequestId", 48, 8, 0, 255, &[]);
    /// The frame's description.
    pub const FRAME: FrameSpec = FrameSpec {
        name: "ReEnableRequest",
        id: Self::ID,
        dlc: DLC,
        cycle_time_ms: 0,
        sender: "HMI",
        signals: &[
            CRC_SIGNAL,
            ALIVE_COUNTER_SIGNAL,
            Self::KEY,
            Self::REQUEST_ID,
        ],
    };

    fn write(&self, w: &mut Writer) -> Result<(), EncodeError> {
        w.raw(&Self::KEY, i64::from(RE_ENABLE_KEY));
        w.raw(&Self::REQUEST_ID, i64::from(self.request_id));
        Ok(())
    }

    fn read(r: &Reader) -> Result<Self, DecodeError> {
        r.int(&Self::KEY)?;
        Ok(Self {
            request_id: r.u8(&Self::REQUEST_ID)?,
        })
    }

    fn values(&self) -> SignalValues {
        SignalValues::from_array([f64::from(RE_ENABLE_KEY), f64::from(self.request_id)])
    }

    fn from_values(values: &[f64]) -> Result<Self, EncodeError> {
        let [key, request_id] = take(values)?;
        int_value(&Self::KEY, key)?;
        Ok(Self {
            request_id: u8_value(&Self::REQUEST_ID, request_id)?,
        })
    }
}
impl_wire_frame!(ReEnableRequest);

/// Drive feedback (ID 0x080, every 1 ms): the actual motor torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveFeedback {
    /// Drive state (byte 1 bits 4-7).
    pub state: DriveState,
    /// Actual motor knee torque (N m), > 0 extends the knee; LSB 0.01 N m, +-300 N m.
    pub motor_torque_nm: f64,
    /// Alive counter of the last command the drive accepted (`None`: none yet; raw 15).
    pub last_command_counter: Option<AliveCounter>,
}

impl DriveFeedback {
    /// CAN ID.
    pub const ID: u16 = DRIVE_FEEDBACK_ID;
    /// Byte 1 bits 4-7.
    pub const STATE: SignalSpec = int_signal("DriveState", 12, 4, 0, 3, DriveState::CHOICES);
    /// Bytes 2-3, signed.
    pub const TORQUE: SignalSpec = scaled_signal(
        "MotorTorque",
        16,
        16,
        true,
        0.01,
        0.0,
        (-300.0, 300.0),
        (-30_000, 30_000),
        "Nm",
    );
    /// Byte 4 bits 0-3 (15 = none).
    pub const LAST_COMMAND_COUNTER: SignalSpec =
        int_signal("LastCommandCounter", 32, 4, 0, 15, &[]);
    /// The frame's description.
    pub const FRAME: FrameSpec = FrameSpec {
        name: "DriveFeedback",
        id: Self::ID,
        dlc: DLC,
        cycle_time_ms: 1,
        sender: "DRIVE",
        signals: &[
            CRC_SIGNAL,
            ALIVE_COUNTER_SIGNAL,
            Self::STATE,
            Self::TORQUE,
            Self::LAST_COMMAND_COUNTER,
        ],
    };

    fn counter_raw(&self) -> u8 {
        self.last_command_counter
            .map_or(AliveCounter::INVALID, AliveCounter::get)
    }

    fn write(&self, w: &mut Writer) -> Result<(), EncodeError> {
        w.raw(&Self::STATE, i64::from(self.state.raw()));
        w.physical(&Self::TORQUE, self.motor_torque_nm)?;
        w.raw(&Self::LAST_COMMAND_COUNTER, i64::from(self.counter_raw()));
        Ok(())
    }

    fn read(r: &Reader) -> Result<Self, DecodeError> {
        Ok(Self {
            state: r.choice(&Self::STATE, DriveState::from_raw)?,
            motor_torque_nm: r.physical(&Self::TORQUE)?,
            last_command_counter: AliveCounter::new(r.u8(&Self::LAST_COMMAND_COUNTER)?),
        })
    }

    fn values(&self) -> SignalValues {
        SignalValues::from_array([
            f64::from(self.state.raw()),
            self.motor_torque_nm,
            f64::from(self.counter_raw()),
        ])
    }

    fn from_values(values: &[f64]) -> Result<Self, EncodeError> {
        let [state, torque, counter] = take(values)?;
        Ok(Self {
            state: choice_value(&Self::STATE, state, DriveState::from_raw)?,
            motor_torque_nm: non_finite_check(&Self::TORQUE, torque)?,
            last_command_counter: AliveCounter::new(u8_value(
                &Self::LAST_COMMAND_COUNTER,
                counter,
            )?),
        })
    }
}
impl_wire_frame!(DriveFeedback);

/// Joint encoders (ID 0x100, every 1 ms), sampled at the cycle instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointEncoder {
    /// The ankle encoder reports a fault (byte 1 bit 4): the angle is not to be used.
    pub ankle_fault: bool,
    /// The knee encoder reports a fault (byte 1 bit 5): the flexion is not to be used.
    pub knee_fault: bool,
    /// Alive counter of the SYNC (KneeTorqueCommand) the angles were sampled on (`None`: no
    /// SYNC seen yet; raw 15).
    pub sync_counter: Option<AliveCounter>,
    /// Ankle angle `phi1` (rad); LSB 4e-7 rad, 0.75..2.4 rad.
    pub ankle_angle_rad: f64,
    /// Knee flexion `kappa = phi1 - phi2` (rad); LSB 4e-7 rad, -0.35..2.45 rad.
    pub knee_flexion_rad: f64,
}

impl JointEncoder {
    /// CAN ID.
    pub const ID: u16 = JOINT_ENCODER_ID;
    /// Byte 1 bit 4.
    pub const ANKLE_FAULT: SignalSpec = int_signal("AnkleEncoderFault", 12, 1, 0, 1, &[]);
    /// Byte 1 bit 5.
    pub const KNEE_FAULT: SignalSpec = int_signal("KneeEncoderFault", 13, 1, 0, 1, &[]);
    /// Bits 14-17 (15 = none).
    pub const SYNC_COUNTER: SignalSpec = int_signal("SyncCounter", 14, 4, 0, 15, &[]);
    /// Bits 18-40.
    pub const ANKLE_ANGLE: SignalSpec = scaled_signal(
        "AnkleAngle",
        18,
        23,
        false,
        4e-7,
        0.0,
        (0.75, 2.4),
        (1_875_000, 6_000_000),
        "rad",
    );
    /// Bits 41-63.
    pub const KNEE_FLEXION: SignalSpec = scaled_signal(
        "KneeFlexion",
        41,
        23,
        false,
        4e-7,
        -0.5,
        (-0.35, 2.45),
        (375_000, 7_375_000),
        "rad",
    );
    /// The frame's description.
    pub const FRAME: FrameSpec = FrameSpec {
        name: "JointEncoder",
        id: Self::ID,
        dlc: DLC,
        cycle_time_ms: 1,
        sender: "ENCODER",
        signals: &[
            CRC_SIGNAL,
            ALIVE_COUNTER_SIGNAL,
            Self::ANKLE_FAULT,
            Self::KNEE_FAULT,
            Self::SYNC_COUNTER,
            Self::ANKLE_ANGLE,
            Self::KNEE_FLEXION,
        ],
    };

    fn sync_raw(&self) -> u8 {
        self.sync_counter
            .map_or(AliveCounter::INVALID, AliveCounter::get)
    }

    fn write(&self, w: &mut Writer) -> Result<(), EncodeError> {
        w.flag(&Self::ANKLE_FAULT, self.ankle_fault);
        w.flag(&Self::KNEE_FAULT, self.knee_fault);
        w.raw(&Self::SYNC_COUNTER, i64::from(self.sync_raw()));
        w.physical(&Self::ANKLE_ANGLE, self.ankle_angle_rad)?;
        w.physical(&Self::KNEE_FLEXION, self.knee_flexion_rad)
    }

    fn read(r: &Reader) -> Result<Self, DecodeError> {
        Ok(Self {
            ankle_fault: r.flag(&Self::ANKLE_FAULT)?,
            knee_fault: r.flag(&Self::KNEE_FAULT)?,
            sync_counter: AliveCounter::new(r.u8(&Self::SYNC_COUNTER)?),
            ankle_angle_rad: r.physical(&Self::ANKLE_ANGLE)?,
            knee_flexion_rad: r.physical(&Self::KNEE_FLEXION)?,
        })
    }

    fn values(&self) -> SignalValues {
        SignalValues::from_array([
            f64::from(u8::from(self.ankle_fault)),
            f64::from(u8::from(self.knee_fault)),
            f64::from(self.sync_raw()),
            self.ankle_angle_rad,
            self.knee_flexion_rad,
        ])
    }

    fn from_values(values: &[f64]) -> Result<Self, EncodeError> {
        let [ankle_fault, knee_fault, sync, ankle, knee] = take(values)?;
        Ok(Self {
            ankle_fault: flag_value(&Self::ANKLE_FAULT, ankle_fault)?,
            knee_fault: flag_value(&Self::KNEE_FAULT, knee_fault)?,
            sync_counter: AliveCounter::new(u8_value(&Self::SYNC_COUNTER, sync)?),
            ankle_angle_rad: non_finite_check(&Self::ANKLE_ANGLE, ankle)?,
            knee_flexion_rad: non_finite_check(&Self::KNEE_FLEXION, knee)?,
        })
    }
}
impl_wire_frame!(JointEncoder);

/// Insole forces (ID 0x110, every 1 ms), sampled at the cycle instant; LSB 0.25 N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Insole {
    /// The insole reports a fault (byte 1 bit 4): no force is to be used.
    pub fault: bool,
    /// Alive counter of the SYNC (KneeTorqueCommand) the forces were sampled on (`None`: no
    /// SYNC seen yet; raw 15).
    pub sync_counter: Option<AliveCounter>,
    /// Toe normal force `F_T,z` (N), -1200..700 N (reads tension near seat-off).
    pub toe_normal_n: f64,
    /// Heel normal force `F_H,z` (N), -200..1840 N.
    pub heel_normal_n: f64,
    /// Toe shear force `F_T,x` (N), +-250 N; LSB 0.5 N.
    pub toe_shear_n: f64,
    /// Heel shear force `F_H,x` (N), +-250 N.
    pub heel_shear_n: f64,
}

impl Insole {
    /// CAN ID.
    pub const ID: u16 = INSOLE_ID;
    /// Byte 1 bit 4.
    pub const FAULT: SignalSpec = int_signal("InsoleFault", 12, 1, 0, 1, &[]);
    /// Bits 13-16 (15 = none).
    pub const SYNC_COUNTER: SignalSpec = int_signal("SyncCounter", 13, 4, 0, 15, &[]);
    /// Bits 17-29.
    pub const TOE_NORMAL: SignalSpec = scaled_signal(
        "ToeNormalForce",
        17,
        13,
        false,
        0.25,
        -1300.0,
        (-1200.0, 700.0),
        (400, 8000),
        "N",
    );
    /// Bits 30-42.
    pub const HEEL_NORMAL: SignalSpec = scaled_signal(
        "HeelNormalForce",
        30,
        13,
        false,
        0.25,
        -200.0,
        (-200.0, 1840.0),
        (0, 8160),
        "N",
    );
    /// Bits 43-52, signed.
    pub const TOE_SHEAR: SignalSpec = scaled_signal(
        "ToeShearForce",
        43,
        10,
        true,
        0.5,
        0.0,
        (-250.0, 250.0),
        (-500, 500),
        "N",
    );
    /// Bits 53-63, signed.
    pub const HEEL_SHEAR: SignalSpec = scaled_signal(
        "HeelShearForce",
        53,
        11,
        true,
        0.25,
        0.0,
        (-250.0, 250.0),
        (-1000, 1000),
        "N",
    );
    /// The frame's description.
    pub const FRAME: FrameSpec = FrameSpec {
        name: "Insole",
        id: Self::ID,
        dlc: DLC,
        cycle_time_ms: 1,
        sender: "INSOLE",
        signals: &[
            CRC_SIGNAL,
            ALIVE_COUNTER_SIGNAL,
            Self::FAULT,
            Self::SYNC_COUNTER,
            Self::TOE_NORMAL,
            Self::HEEL_NORMAL,
            Self::TOE_SHEAR,
            Self::HEEL_SHEAR,
        ],
    };

    fn write(&self, w: &mut Writer) -> Result<(), EncodeError> {
        w.flag(&Self::FAULT, self.fault);
        w.raw(
            &Self::SYNC_COUNTER,
            i64::from(
                self.sync_counter
                    .map_or(AliveCounter::INVALID, AliveCounter::get),
            ),
        );
        w.physical(&Self::TOE_NORMAL, self.toe_normal_n)?;
        w.physical(&Self::HEEL_NORMAL, self.heel_normal_n)?;
        w.physical(&Self::TOE_SHEAR, self.toe_shear_n)?;
        w.physical(&Self::HEEL_SHEAR, self.heel_shear_n)
    }

    fn read(r: &Reader) -> Result<Self, DecodeError> {
        Ok(Self {
            fault: r.flag(&Self::FAULT)?,
            sync_counter: AliveCounter::new(r.u8(&Self::SYNC_COUNTER)?),
            toe_normal_n: r.physical(&Self::TOE_NORMAL)?,
            heel_normal_n: r.physical(&Self::HEEL_NORMAL)?,
            toe_shear_n: r.physical(&Self::TOE_SHEAR)?,
            heel_shear_n: r.physical(&Self::HEEL_SHEAR)?,
        })
    }

    fn values(&self) -> SignalValues {
        SignalValues::from_array([
            f64::from(u8::from(self.fault)),
            f64::from(
                self.sync_counter
                    .map_or(AliveCounter::INVALID, AliveCounter::get),
            ),
            self.toe_normal_n,
            self.heel_normal_n,
            self.toe_shear_n,
            self.heel_shear_n,
        ])
    }

    fn from_values(values: &[f64]) -> Result<Self, EncodeError> {
        let [fault, sync, toe_normal, heel_normal, toe_shear, heel_shear] = take(values)?;
        Ok(Self {
            fault: flag_value(&Self::FAULT, fault)?,
            sync_counter: AliveCounter::new(u8_value(&Self::SYNC_COUNTER, sync)?),
            toe_normal_n: non_finite_check(&Self::TOE_NORMAL, toe_normal)?,
            heel_normal_n: non_finite_check(&Self::HEEL_NORMAL, heel_normal)?,
            toe_shear_n: non_finite_check(&Self::TOE_SHEAR, toe_shear)?,
            heel_shear_n: non_finite_check(&Self::HEEL_SHEAR, heel_shear)?,
        })
    }
}
impl_wire_frame!(Insole);

/// Estimator status and heartbeat (ID 0x200, every 10 ms).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EstimatorStatus {
    /// Supervisor state (byte 1 bits 4-7).
    pub state: EstimatorState,
    /// Active or latched fault.
    pub fault: FaultCode,
    /// Version of the wire contract ([`PROTOCOL_VERSION`]).
    pub protocol_version: u8,
    /// Received frames that failed a check (wrapping).
    pub rejected_frames: u16,
    /// Cycles whose command missed its deadline (wrapping).
    pub deadline_misses: u8,
    /// [`ReEnableRequest::request_id`] of the last accepted re-enable (0 before the first).
    pub re_enable_ack: u8,
}

impl EstimatorStatus {
    /// CAN ID.
    pub const ID: u16 = ESTIMATOR_STATUS_ID;
    /// Byte 1 bits 4-7.
    pub const STATE: SignalSpec =
        int_signal("EstimatorState", 12, 4, 0, 5, EstimatorState::CHOICES);
    /// Byte 2.
    pub const FAULT: SignalSpec = int_signal("FaultCode", 16, 8, 0, 13, FaultCode::CHOICES);
    /// Byte 3.
    pub const PROTOCOL_VERSION: SignalSpec = int_signal("ProtocolVersion", 24, 8, 0, 255, &[]);
    /// Bytes 4-5.
    pub const REJECTED: SignalSpec = int_signal("RejectedFrameCount", 32, 16, 0, 65_535, &[]);
    /// Byte 6.
    pub const MISSES: SignalSpec = int_signal("DeadlineMissCount", 48, 8, 0, 255, &[]);
    /// Byte 7.
    pub const RE_ENABLE_ACK: SignalSpec = int_signal("ReEnableAck", 56, 8, 0, 255, &[]);
    /// The frame's description.
    pub const FRAME: FrameSpec = FrameSpec {
        name: "EstimatorStatus",
        id: Self::ID,
        dlc: DLC,
        cycle_time_ms: 10,
        sender: "ESTIMATOR",
        signals: &[
            CRC_SIGNAL,
            ALIVE_COUNTER_SIGNAL,
            Self::STATE,
            Self::FAULT,
            Self::PROTOCOL_VERSION,
            Self::REJECTED,
            Self::MISSES,
            Self::RE_ENABLE_ACK,
        ],
    };

    fn write(&self, w: &mut Writer) -> Result<(), EncodeError> {
        w.raw(&Self::STATE, i64::from(self.state.raw()));
        w.raw(&Self::FAULT, i64::from(self.fault.raw()));
        w.raw(&Self::PROTOCOL_VERSION, i64::from(self.protocol_version));
        w.raw(&Self::REJECTED, i64::from(self.rejected_frames));
        w.raw(&Self::MISSES, i64::from(self.deadline_misses));
        w.raw(&Self::RE_ENABLE_ACK, i64::from(self.re_enable_ack));
        Ok(())
    }

    fn read(r: &Reader) -> Result<Self, DecodeError> {
        Ok(Self {
            state: r.choice(&Self::STATE, EstimatorState::from_raw)?,
            fault: r.choice(&Self::FAULT, FaultCode::from_raw)?,
            protocol_version: r.u8(&Self::PROTOCOL_VERSION)?,
            rejected_frames: r.u16(&Self::REJECTED)?,
            deadline_misses: r.u8(&Self::MISSES)?,
            re_enable_ack: r.u8(&Self::RE_ENABLE_ACK)?,
        })
    }

    fn values(&self) -> SignalValues {
        SignalValues::from_array([
            f64::from(self.state.raw()),
            f64::from(self.fault.raw()),
            f64::from(self.protocol_version),
            f64::from(self.rejected_frames),
            f64::from(self.deadline_misses),
            f64::from(self.re_enable_ack),
        ])
    }

    fn from_values(values: &[f64]) -> Result<Self, EncodeError> {
        let [state, fault, version, rejected, misses, ack] = take(values)?;
        Ok(Self {
            state: choice_value(&Self::STATE, state, EstimatorState::from_raw)?,
            fault: choice_value(&Self::FAULT, fault, FaultCode::from_raw)?,
            protocol_version: u8_value(&Self::PROTOCOL_VERSION, version)?,
            rejected_frames: u16_value(&Self::REJECTED, rejected)?,
            deadline_misses: u8_value(&Self::MISSES, misses)?,
            re_enable_ack: u8_value(&Self::RE_ENABLE_ACK, ack)?,
        })
    }
}
impl_wire_frame!(EstimatorStatus);

// ---------------------------------------------------------------------------------------------
// Any frame
// ---------------------------------------------------------------------------------------------

/// Every frame of the contract, in ID (priority) order.
pub const FRAMES: [&FrameSpec; 8] = [
    &EStop::FRAME,
    &KneeTorqueCommand::FRAME,
    &TorqueLimitRequest::FRAME,
    &ReEnableRequest::FRAME,
    &DriveFeedback::FRAME,
    &JointEncoder::FRAME,
    &Insole::FRAME,
    &EstimatorStatus::FRAME,
];

/// The description of the frame with CAN ID `id`.
pub fn frame_spec(id: u32) -> Option<&'static FrameSpec> {
    FRAMES.iter().copied().find(|f| u32::from(f.id) == id)
}

/// The description of the frame called `name` (as in the DBC).
pub fn frame_spec_by_name(name: &str) -> Option<&'static FrameSpec> {
    FRAMES.iter().copied().find(|f| f.name == name)
}

/// Any decoded frame of the contract.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Frame {
    /// 0x010.
    EStop(EStop),
    /// 0x020.
    KneeTorqueCommand(KneeTorqueCommand),
    /// 0x030.
    TorqueLimitRequest(TorqueLimitRequest),
    /// 0x040.
    ReEnableRequest(ReEnableRequest),
    /// 0x080.
    DriveFeedback(DriveFeedback),
    /// 0x100.
    JointEncoder(JointEncoder),
    /// 0x110.
    Insole(Insole),
    /// 0x200.
    EstimatorStatus(EstimatorStatus),
}

impl Frame {
    /// The frame's description.
    pub const fn spec(&self) -> &'static FrameSpec {
        match self {
            Self::EStop(_) => EStop::SPEC,
            Self::KneeTorqueCommand(_) => KneeTorqueCommand::SPEC,
            Self::TorqueLimitRequest(_) => TorqueLimitRequest::SPEC,
            Self::ReEnableRequest(_) => ReEnableRequest::SPEC,
            Self::DriveFeedback(_) => DriveFeedback::SPEC,
            Self::JointEncoder(_) => JointEncoder::SPEC,
            Self::Insole(_) => Insole::SPEC,
            Self::EstimatorStatus(_) => EstimatorStatus::SPEC,
        }
    }

    /// CAN ID.
    pub const fn id(&self) -> u16 {
        self.spec().id
    }

    /// Encodes with the E2E header for `counter` (see [`WireFrame::encode`]).
    pub fn encode(&self, counter: AliveCounter) -> Result<Encoded, EncodeError> {
        match self {
            Self::EStop(f) => f.encode(counter),
            Self::KneeTorqueCommand(f) => f.encode(counter),
            Self::TorqueLimitRequest(f) => f.encode(counter),
            Self::ReEnableRequest(f) => f.encode(counter),
            Self::DriveFeedback(f) => f.encode(counter),
            Self::JointEncoder(f) => f.encode(counter),
            Self::Insole(f) => f.encode(counter),
            Self::EstimatorStatus(f) => f.encode(counter),
        }
    }

    /// The payload values in [`FrameSpec::payload`] order (see [`SignalValues`]).
    pub fn values(&self) -> SignalValues {
        match self {
            Self::EStop(f) => f.values(),
            Self::KneeTorqueCommand(f) => f.values(),
            Self::TorqueLimitRequest(f) => f.values(),
            Self::ReEnableRequest(f) => f.values(),
            Self::DriveFeedback(f) => f.values(),
            Self::JointEncoder(f) => f.values(),
            Self::Insole(f) => f.values(),
            Self::EstimatorStatus(f) => f.values(),
        }
    }

    /// Builds the frame with CAN ID `id` from its payload values in [`FrameSpec::payload`]
    /// order. Physical values are only checked for finiteness (encoding clamps them); table,
    /// flag and integer values must be integral and carried by their signal.
    pub fn from_values(id: u32, values: &[f64]) -> Result<Self, EncodeError> {
        match u16::try_from(id) {
            Ok(ESTOP_ID) => EStop::from_values(values).map(Self::EStop),
            Ok(KNEE_TORQUE_COMMAND_ID) => {
                KneeTorqueCommand::from_values(values).map(Self::KneeTorqueCommand)
            }
            Ok(TORQUE_LIMIT_REQUEST_ID) => {
                TorqueLimitRequest::from_values(values).map(Self::TorqueLimitRequest)
            }
            Ok(RE_ENABLE_REQUEST_ID) => {
                ReEnableRequest::from_values(values).map(Self::ReEnableRequest)
            }
            Ok(DRIVE_FEEDBACK_ID) => DriveFeedback::from_values(values).map(Self::DriveFeedback),
            Ok(JOINT_ENCODER_ID) => JointEncoder::from_values(values).map(Self::JointEncoder),
            Ok(INSOLE_ID) => Insole::from_values(values).map(Self::Insole),
            Ok(ESTIMATOR_STATUS_ID) => {
                EstimatorStatus::from_values(values).map(Self::EstimatorStatus)
            }
            _ => Err(EncodeError::UnknownId { id }),
        }
    }
}

/// Decodes any frame of the contract from its CAN ID and data (the DLC is the data's length).
/// Never panics, for any ID and any number of bytes. Does not check the E2E header.
pub fn decode_any(id: u32, data: &[u8]) -> Result<Frame, DecodeError> {
    let dlc = u8::try_from(data.len()).unwrap_or(u8::MAX);
    match u16::try_from(id) {
        Ok(ESTOP_ID) => EStop::decode(id, dlc, data).map(Frame::EStop),
        Ok(KNEE_TORQUE_COMMAND_ID) => {
            KneeTorqueCommand::decode(id, dlc, data).map(Frame::KneeTorqueCommand)
        }
        Ok(TORQUE_LIMIT_REQUEST_ID) => {
            TorqueLimitRequest::decode(id, dlc, data).map(Frame::TorqueLimitRequest)
        }
        Ok(RE_ENABLE_REQUEST_ID) => {
            ReEnableRequest::decode(id, dlc, data).map(Frame::ReEnableRequest)
        }
        Ok(DRIVE_FEEDBACK_ID) => DriveFeedback::decode(id, dlc, data).map(Frame::DriveFeedback),
        Ok(JOINT_ENCODER_ID) => JointEncoder::decode(id, dlc, data).map(Frame::JointEncoder),
        Ok(INSOLE_ID) => Insole::decode(id, dlc, data).map(Frame::Insole),
        Ok(ESTIMATOR_STATUS_ID) => {
            EstimatorStatus::decode(id, dlc, data).map(Frame::EstimatorStatus)
        }
        _ => Err(DecodeError::UnknownId { id }),
    }
}

// ---------------------------------------------------------------------------------------------
// Bus load (DESIGN.md section 7)
// ---------------------------------------------------------------------------------------------

/// Bits on the wire of a classic base-format (11-bit ID) data frame with `data_len` bytes,
/// without stuff bits: SOF, ID, RTR, IDE, r0, DLC (19), data, CRC with delimiter (16), ACK slot
/// and delimiter (2), EOF (7) and the intermission (3). 111 for 8 bytes.
pub const fn frame_bits_nominal(data_len: u8) -> u32 {
    19 + 8 * data_len as u32 + 16 + 2 + 7 + 3
}

/// Bits of the same frame with worst-case bit stuffing: one stuff bit after every four bits of
/// the stuffed region (SOF to the end of the CRC sequence, 34 + 8 n bits), i.e.
/// `floor((34 + 8 n - 1) / 4)` more. 135 for 8 bytes.
pub const fn frame_bits_worst_case(data_len: u8) -> u32 {
    frame_bits_nominal(data_len) + (34 + 8 * data_len as u32 - 1) / 4
}
