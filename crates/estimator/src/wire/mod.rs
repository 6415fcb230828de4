//! The CAN wire contract: frame layouts, their codec and the end-to-end (E2E) protection
//! (DESIGN.md section 7).
//!
//! The contract is the DBC file `python/orthosis/data/orthosis.dbc`. Every fact of it (IDs, DLC,
//! bit positions, factors, offsets, ranges, cycle times, value tables, the protocol version and
//! the bit rate) reaches this crate through [`frames`], which `tools/gen_wire.py` generates from
//! the DBC; `make test` fails while the generated file is stale. The rest is written by hand:
//!
//! * [`crc`]: CRC-8/SAE-J1850 and the E2E CRC over the data ID and bytes 1..7;
//! * [`e2e`]: the alive counter, [`protect`] (sender) and [`E2eState`] (receiver);
//! * [`spec`]: the descriptions of signals and frames the generated code fills in;
//! * [`codec`]: the bit-level reader and writer, the [`WireFrame`] trait and the codec errors;
//! * [`bus_load`]: the bits a frame occupies on the bus;
//! * [`sample`]: the one mapping of an estimator [`Sample`](crate::Sample) onto sensor frames.
//!
//! Classic CAN, 11-bit identifiers, DLC 8, Intel (little-endian) byte order: a signal starting at
//! bit `b` with `n` bits occupies bits `b .. b + n` of the frame read as one little-endian `u64`.
//! Physical value = `raw * factor + offset`.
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

pub mod bus_load;
pub mod codec;
pub mod crc;
pub mod e2e;
pub mod frames;
pub mod sample;
pub mod spec;

pub use bus_load::{frame_bits_nominal, frame_bits_worst_case};
pub use codec::{DecodeError, EncodeError, Encoded, SignalValues, WireFrame};
pub use crc::{crc8_sae_j1850, e2e_crc, CRC8_CHECK, CRC8_INIT, CRC8_POLY, CRC8_XOROUT};
pub use e2e::{protect, AliveCounter, E2eError, E2eOk, E2eState, E2eStats, E2eStatus};
pub use frames::*;
pub use sample::SampleFrames;
pub use spec::{frame_spec, frame_spec_by_name, FrameSpec, SignalSpec};
