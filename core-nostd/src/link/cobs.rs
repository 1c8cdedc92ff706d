//! Consistent Overhead Byte Stuffing (S. Cheshire and M. Baker, "Consistent Overhead Byte
//! Stuffing", IEEE/ACM Transactions on Networking 7(2), 1999), the framing of the
//! firmware <-> host link: the encoded block holds no 0x00 byte, so 0x00 delimits frames.
//!
//! Each block starts with a code byte `c` (1..=255): `c - 1` data bytes follow, and unless
//! `c == 0xFF` or the block ends the input, one 0x00 data byte is implied after them. The
//! overhead is at most one byte per 254 data bytes plus one ([`max_encoded_len`]).

/// Why a COBS block could not be decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CobsError {
    /// A 0x00 byte inside the block (COBS output never holds one).
    ZeroByte,
    /// A code byte promises more data bytes than the block has.
    Truncated,
    /// The output buffer is too small for the encoding or the decoding.
    OutputTooSmall,
}

/// The longest COBS encoding of `n` data bytes (delimiter not included).
pub const fn max_encoded_len(n: usize) -> usize {
    n + n / 254 + 1
}

/// Encodes `data` into `out`, returning the encoded length. The output holds no 0x00.
pub fn encode(data: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    if out.len() < max_encoded_len(data.len()) {
        return Err(CobsError::OutputTooSmall);
    }
    let mut code_at = 0;
    let mut w = 1;
    let mut code: u8 = 1;
    for &b in data {
        if b == 0 {
            out[code_at] = code;
            code_at = w;
            w += 1;
            code = 1;
        } else {
            out[w] = b;
            w += 1;
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = w;
                w += 1;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    Ok(w)
}

/// Decodes one COBS block (without its delimiter) into `out`, returning the data length.
pub fn decode(block: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    let mut r = 0;
    let mut w = 0;
    while r < block.len() {
        let code = block[r];
        if code == 0 {
            return Err(CobsError::ZeroByte);
        }
        r += 1;
        let run = code as usize - 1;
        let Some(bytes) = block.get(r..r + run) else { return Err(CobsError::Truncated) };
        if bytes.contains(&0) {
            return Err(CobsError::ZeroByte);
        }
        let Some(dst) = out.get_mut(w..w + run) else { return Err(CobsError::OutputTooSmall) };
        dst.copy_from_slice(bytes);
        w += run;
        r += run;
        if code != 0xFF && r < block.len() {
            let Some(z) = out.get_mut(w) else { return Err(CobsError::OutputTooSmall) };
            *z = 0;
            w += 1;
        }
    }
    Ok(w)
}

/// Decodes one COBS block in place (the data is never longer than its encoding, and each
/// byte is written at or before where it was read), returning the data length.
pub fn decode_in_place(buf: &mut [u8]) -> Result<usize, CobsError> {
    let mut r = 0;
    let mut w = 0;
    let len = buf.len();
    while r < len {
        let code = buf[r];
        if code == 0 {
            return Err(CobsError::ZeroByte);
        }
        r += 1;
        let run = code as usize - 1;
        if r + run > len {
            return Err(CobsError::Truncated);
        }
        if buf[r..r + run].contains(&0) {
            return Err(CobsError::ZeroByte);
        }
        buf.copy_within(r..r + run, w);
        w += run;
        r += run;
        if code != 0xFF && r < len {
            buf[w] = 0;
            w += 1;
        }
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The examples of the COBS paper / its Wikipedia article (data -> encoding).
    #[test]
    fn known_encodings() {
        let cases: &[(&[u8], &[u8])] = &[
            (&[], &[0x01]),
            (&[0x00], &[0x01, 0x01]),
            (&[0x00, 0x00], &[0x01, 0x01, 0x01]),
            (&[0x00, 0x11, 0x00], &[0x01, 0x02, 0x11, 0x01]),
            (&[0x11, 0x22, 0x00, 0x33], &[0x03, 0x11, 0x22, 0x02, 0x33]),
            (&[0x11, 0x22, 0x33, 0x44], &[0x05, 0x11, 0x22, 0x33, 0x44]),
            (&[0x11, 0x00, 0x00, 0x00], &[0x02, 0x11, 0x01, 0x01, 0x01]),
        ];
        for (data, enc) in cases {
            let mut out = [0u8; 16];
            let n = encode(data, &mut out).unwrap();
            assert_eq!(&out[..n], *enc, "encode {data:02x?}");
            let mut back = [0u8; 16];
            let m = decode(enc, &mut back).unwrap();
            assert_eq!(&back[..m], *data, "decode {enc:02x?}");
            let mut inplace = [0u8; 16];
            inplace[..enc.len()].copy_from_slice(enc);
            let m = decode_in_place(&mut inplace[..enc.len()]).unwrap();
            assert_eq!(&inplace[..m], *data, "decode in place {enc:02x?}");
        }
    }

    #[test]
    fn long_runs_split_at_254() {
        for len in [253usize, 254, 255, 508, 509, 600] {
            let data: std::vec::Vec<u8> = (0..len).map(|i| (i % 255 + 1) as u8).collect();
            let mut out = [0u8; 700];
            let n = encode(&data, &mut out).unwrap();
            assert!(n <= max_encoded_len(len));
            assert!(!out[..n].contains(&0));
            let mut back = [0u8; 700];
            let m = decode(&out[..n], &mut back).unwrap();
            assert_eq!(&back[..m], &data[..]);
        }
    }

    #[test]
    fn bad_blocks_are_errors() {
        let mut out = [0u8; 8];
        assert_eq!(decode(&[0x03, 0x11], &mut out), Err(CobsError::Truncated));
        assert_eq!(decode(&[0x02, 0x00], &mut out), Err(CobsError::ZeroByte));
        assert_eq!(decode(&[0x00], &mut out), Err(CobsError::ZeroByte));
        assert_eq!(decode_in_place(&mut [0x03, 0x11]), Err(CobsError::Truncated));
        assert_eq!(decode_in_place(&mut [0x02, 0x00]), Err(CobsError::ZeroByte));
        assert_eq!(decode(&[0x09, 1, 2, 3, 4, 5, 6, 7, 8], &mut out[..4]), Err(CobsError::OutputTooSmall));
        assert_eq!(encode(&[1, 2, 3], &mut out[..3]), Err(CobsError::OutputTooSmall));
    }
}
