//! MSB-first bit packing shared by the synthesis encoders.

/// Writes the low `width` bits of `value` into `buf` at MSB-first bit offset `start`
/// (0 = the most significant bit of `buf[0]`). Bits beyond the buffer are ignored.
pub fn put_bits(buf: &mut [u8], start: usize, width: usize, value: u64) {
    for k in 0..width {
        let bit = (value >> (width - 1 - k)) & 1;
        let pos = start + k;
        let (byte, shift) = (pos / 8, 7 - (pos % 8));
        if let Some(b) = buf.get_mut(byte) {
            if bit == 1 {
                *b |= 1 << shift;
            } else {
                *b &= !(1 << shift);
            }
        }
    }
}
