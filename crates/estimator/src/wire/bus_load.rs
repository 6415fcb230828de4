//! The bits a frame occupies on the bus (DESIGN.md section 7): what the bus load of the contract
//! is computed from, at the DBC's bit rate [`BIT_RATE_BPS`](super::BIT_RATE_BPS).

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
