//! Sample time: the node is the bus's time master. The KneeTorqueCommand it sends at the start of
//! every cycle is the SYNC of that cycle's sample; the sensors sample on its reception and echo
//! its alive counter (`SyncCounter`). [`SyncRing`] maps an echoed counter back to the sample index,
//! [`InputBuffer`] keeps the last readings of one input by sample index (fixed size, no
//! allocation), so that a reading is used for the sample it was taken at, whatever its arrival
//! time: a late or reordered frame within the delay horizon costs latency, never accuracy.

use super::Verdict;
use crate::estimator::{Estimates, InputValidity};
use crate::wire::AliveCounter;

/// Largest `delay_horizon_cycles`: the assist loop's delay tolerance. The command is computed
/// from the newest complete sample, at most `H` cycles old, and applied one cycle later; at
/// `H = 8` that is 9 ms, an order of magnitude below the timing errors shown to matter for an
/// assist (about 60 ms, docs/design.md section 3a), and it keeps the worst cycle at 9 estimator
/// steps.
pub const MAX_DELAY_HORIZON_CYCLES: u8 = 8;

/// Samples stepped in one cycle at most (catch-up after a delay, bounded work).
pub const MAX_STEPS_PER_CYCLE: usize = MAX_DELAY_HORIZON_CYCLES as usize + 1;

/// Slots of the sample buffers: a power of two above the 15 counter values, so that every sample
/// an echo can name (the last 15) has its own slot.
const SLOTS: usize = 16;

fn index(sample: u64) -> usize {
    (sample % SLOTS as u64) as usize
}

/// The SYNC counter of each recent sample, and whether that SYNC went out late.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct SyncRing {
    entries: [(u64, u8, bool); SLOTS],
}

impl SyncRing {
    pub(super) const EMPTY: Self = Self {
        entries: [(u64::MAX, AliveCounter::INVALID, false); SLOTS],
    };

    /// Sample `sample` was (or is being) taken on the SYNC with `counter`; `late`: the caller
    /// sent that SYNC too late after the sample instant for its readings to be used.
    pub(super) fn record(&mut self, sample: u64, counter: AliveCounter, late: bool) {
        if let Some(e) = self.entries.get_mut(index(sample)) {
            *e = (sample, counter.get(), late);
        }
    }

    /// The newest sample at or before `cycle` whose SYNC carried `counter` (the last 15 samples;
    /// `None` if none did: a reading not in step with this node), and whether its SYNC was late.
    pub(super) fn sample_of(&self, cycle: u64, counter: AliveCounter) -> Option<(u64, bool)> {
        for age in 0..u64::from(AliveCounter::MODULUS) {
            let s = cycle.checked_sub(age)?;
            if let Some(&(at, c, late)) = self.entries.get(index(s)) {
                if at == s && c == counter.get() {
                    return Some((s, late));
                }
            }
        }
        None
    }

    /// The SYNC of `sample` went out late: its readings are not used.
    pub(super) fn late(&self, sample: u64) -> bool {
        self.entries
            .get(index(sample))
            .is_some_and(|&(at, _, late)| at == sample && late)
    }
}

/// One input's reading of one sample: the decoded frame and its verdict (ACCEPTED, or
/// SENSOR_FAULT / IMPLAUSIBLE: the sample has this input, and it is invalid).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Slot<T> {
    pub(super) sample: u64,
    pub(super) reading: T,
    pub(super) verdict: Verdict,
}

/// The last readings of one input, by sample index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct InputBuffer<T: Copy> {
    slots: [Option<Slot<T>>; SLOTS],
    /// The worst verdict of this input's frames that could not be placed in a sample (CRC,
    /// range, late, ...) since the input was last lost: the cause of the next lost sample.
    pub(super) unplaced: Option<Verdict>,
    /// The alive counter of the last frame placed (a frame repeating it is REPEATED).
    pub(super) last_alive: Option<u8>,
}

impl<T: Copy> InputBuffer<T> {
    pub(super) const EMPTY: Self = Self {
        slots: [None; SLOTS],
        unplaced: None,
        last_alive: None,
    };

    /// The reading of `sample`, if buffered.
    pub(super) fn get(&self, sample: u64) -> Option<Slot<T>> {
        self.slots
            .get(index(sample))
            .copied()
            .flatten()
            .filter(|s| s.sample == sample)
    }

    /// Stores the reading of `sample` (replacing a reading 16 samples older).
    pub(super) fn put(&mut self, sample: u64, reading: T, verdict: Verdict) {
        if let Some(slot) = self.slots.get_mut(index(sample)) {
            *slot = Some(Slot {
                sample,
                reading,
                verdict,
            });
        }
    }
}

/// One sample stepped by the estimator bundle in a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteppedSample {
    /// Sample index (the cycle whose SYNC it was taken on).
    pub sample: u64,
    /// Every input of the sample arrived within the horizon (none lost).
    pub complete: bool,
    /// The validity the estimator stepped with.
    pub inputs: InputValidity,
    /// The estimates of the sample.
    pub estimates: Estimates,
}

/// The samples stepped in the last cycle (at most [`MAX_STEPS_PER_CYCLE`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SteppedLog {
    items: [Option<SteppedSample>; MAX_STEPS_PER_CYCLE],
    len: usize,
}

impl SteppedLog {
    pub(super) const EMPTY: Self = Self {
        items: [None; MAX_STEPS_PER_CYCLE],
        len: 0,
    };

    pub(super) fn clear(&mut self) {
        self.len = 0;
    }

    pub(super) fn push(&mut self, s: SteppedSample) {
        if let Some(slot) = self.items.get_mut(self.len) {
            *slot = Some(s);
            self.len += 1;
        }
    }

    pub(super) fn len(&self) -> usize {
        self.len
    }

    /// The `i`-th sample stepped in the last cycle, in sample order.
    pub(super) fn get(&self, i: usize) -> Option<&SteppedSample> {
        if i < self.len {
            self.items.get(i).and_then(Option::as_ref)
        } else {
            None
        }
    }
}

/// Running totals of the samples the node has stepped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SampleCounts {
    /// Samples stepped.
    pub stepped: u64,
    /// Samples stepped without their encoder reading (it never came within the horizon).
    pub lost_encoder: u64,
    /// Samples stepped without their insole reading.
    pub lost_insole: u64,
    /// Samples stepped with any input missing.
    pub lost: u64,
}
