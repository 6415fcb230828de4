//! CRC-8/SAE-J1850 and the E2E CRC of a frame.

use super::frames::FRAME_LEN;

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
