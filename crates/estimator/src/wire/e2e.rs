//! The E2E protection of every frame: the alive counter, [`protect`] on the sending side and
//! [`E2eState`] on the receiving side.

use core::fmt;

use super::crc::e2e_crc;
use super::frames::FRAME_LEN;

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

    /// The counter of the frame with index `n` (0 for the first) of a sender that starts at 0:
    /// `n` steps of [`AliveCounter::next`] from [`AliveCounter::ZERO`].
    pub const fn nth(n: u64) -> Self {
        Self((n % Self::MODULUS as u64) as u8)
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

impl E2eError {
    /// The error's name: `LENGTH`, `CRC`, `INVALID_COUNTER`, `REPEATED` or `WRONG_SEQUENCE`.
    pub const fn kind(&self) -> &'static str {
        match self {
            Self::Length { .. } => "LENGTH",
            Self::Crc { .. } => "CRC",
            Self::InvalidCounter => "INVALID_COUNTER",
            Self::Repeated { .. } => "REPEATED",
            Self::WrongSequence { .. } => "WRONG_SEQUENCE",
        }
    }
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

impl E2eStatus {
    /// The status's name: `INITIAL`, `OK`, `OK_SOME_LOST` or `RESYNC`.
    pub const fn label(self) -> &'static str {
        match self {
            Self::Initial => "INITIAL",
            Self::Ok => "OK",
            Self::OkSomeLost => "OK_SOME_LOST",
            Self::Resync => "RESYNC",
        }
    }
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
            return Ok(self.accept(counter, 0, E2eStatus::Initial));
        };
        let delta = counter.delta_from(last);
        if delta == 0 {
            return Err(E2eError::Repeated {
                counter: counter.get(),
            });
        }
        if delta <= self.max_delta {
            let lost = delta - 1;
            let status = if lost == 0 {
                E2eStatus::Ok
            } else {
                E2eStatus::OkSomeLost
            };
            return Ok(self.accept(counter, lost, status));
        }
        if self.candidate.map(AliveCounter::next) == Some(counter) {
            return Ok(self.accept(counter, 0, E2eStatus::Resync));
        }
        self.candidate = Some(counter);
        Err(E2eError::WrongSequence { delta })
    }

    /// Takes `counter` as the last accepted one.
    fn accept(&mut self, counter: AliveCounter, lost: u8, status: E2eStatus) -> E2eOk {
        self.last = Some(counter);
        self.candidate = None;
        E2eOk {
            counter,
            lost,
            status,
        }
    }
}
