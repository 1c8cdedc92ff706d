//! Aircraft identification characters: the 6-bit subset of IA-5 used by ES identification
//! (DO-260B §2.2.3.2.5) and Comm-B BDS 2,0 (ICAO Doc 9871 Table A-2-32): 8 characters.

/// 6-bit code -> ASCII; `#` marks codes with no character.
const CHARSET: &[u8; 64] = b"#ABCDEFGHIJKLMNOPQRSTUVWXYZ##### ###############0123456789######";

/// Eight identification characters as ASCII, trailing spaces kept.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Callsign(pub [u8; 8]);

impl Callsign {
    /// From the 48-bit character field (8 x 6 bits, first character in the top bits).
    pub fn from_bits(field: u64) -> Self {
        let mut chars = [b' '; 8];
        for (i, c) in chars.iter_mut().enumerate() {
            let code = (field >> (42 - 6 * i)) & 0x3F;
            *c = CHARSET[code as usize];
        }
        Self(chars)
    }

    /// True when every character is a letter, digit or space (no `#`).
    pub fn is_valid(&self) -> bool {
        !self.0.contains(&b'#')
    }

    /// The characters without trailing spaces (readsb's `flight` keeps them; JSON output
    /// may choose either).
    pub fn trimmed(&self) -> &str {
        let end = self.0.iter().rposition(|&c| c != b' ').map_or(0, |p| p + 1);
        // Every byte comes from CHARSET, which is ASCII.
        core::str::from_utf8(&self.0[..end]).unwrap_or("")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn charset_codes() {
        // "KLM1023 " from 8D4840D6202CC371C32CE0576098 (ME bits 9-56).
        let me: u64 = 0x20_2CC3_71C3_2CE0;
        let c = Callsign::from_bits(me & 0xFFFF_FFFF_FFFF);
        assert_eq!(&c.0, b"KLM1023 ");
        assert_eq!(c.trimmed(), "KLM1023");
        assert!(c.is_valid());
        assert!(!Callsign::from_bits(0).is_valid());
    }
}
