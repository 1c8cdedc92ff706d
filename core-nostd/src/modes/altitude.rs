//! Altitude and identity code fields (Annex 10 Vol. IV §3.1.2.6.5.4 AC, §3.1.2.6.7.1 ID;
//! DO-260B §2.2.3.2.3.4 for the 12-bit ES altitude) and the Gillham (Mode C) code.
//!
//! Bit order of the 13-bit AC/ID fields (first transmitted first):
//! `C1 A1 C2 A2 C4 A4 M/X B1 Q/D1 B2 D2 B4 D4`. The 12-bit ES field drops M.
//! Q = 1: the 11 remaining bits count 25 ft from -1000 ft. Q = 0: Gillham, 100 ft steps:
//! `D2 D4 A1 A2 A4 B1 B2 B4` is a reflected Gray code of 500 ft steps and `C1 C2 C4`
//! a 5-value cycle of 100 ft steps, reflected on odd 500 ft steps.
//! Metric altitudes (M = 1) are not decoded (dump1090-fa does the same): `None`.

const C1: u16 = 1 << 12;
const A1: u16 = 1 << 11;
const C2: u16 = 1 << 10;
const A2: u16 = 1 << 9;
const C4: u16 = 1 << 8;
const A4: u16 = 1 << 7;
const M_BIT: u16 = 1 << 6;
const B1: u16 = 1 << 5;
const Q_BIT: u16 = 1 << 4;
const B2: u16 = 1 << 3;
const D2: u16 = 1 << 2;
const B4: u16 = 1 << 1;
const D4: u16 = 1;

#[inline]
fn bit(code: u16, mask: u16) -> u16 {
    u16::from(code & mask != 0)
}

/// Decodes a 13-bit AC field (DF0/4/16/20) to feet. `None`: no altitude (all zero),
/// metric, or an impossible Gillham code.
pub fn decode_ac13(ac13: u16) -> Option<i32> {
    let ac13 = ac13 & 0x1FFF;
    if ac13 == 0 || ac13 & M_BIT != 0 {
        return None;
    }
    if ac13 & Q_BIT != 0 {
        let n = ((ac13 & 0x1F80) >> 2) | ((ac13 & 0x20) >> 1) | (ac13 & 0x0F);
        return Some(i32::from(n) * 25 - 1000);
    }
    gillham_to_feet(ac13)
}

/// Decodes the 12-bit altitude of an ES airborne position (TC 9-18) to feet.
pub fn decode_ac12(ac12: u16) -> Option<i32> {
    let ac12 = ac12 & 0xFFF;
    decode_ac13(((ac12 & 0xFC0) << 1) | (ac12 & 0x3F))
}

/// Gillham (Mode C) code, given in the AC13 bit layout (M and Q must be 0), to feet.
pub fn gillham_to_feet(code: u16) -> Option<i32> {
    let c_gray = (bit(code, C1) << 2) | (bit(code, C2) << 1) | bit(code, C4);
    let five_gray = (bit(code, D2) << 7)
        | (bit(code, D4) << 6)
        | (bit(code, A1) << 5)
        | (bit(code, A2) << 4)
        | (bit(code, A4) << 3)
        | (bit(code, B1) << 2)
        | (bit(code, B2) << 1)
        | bit(code, B4);
    if code & (Q_BIT | M_BIT) != 0 || c_gray == 0 {
        return None;
    }
    let mut hundreds = gray_to_binary(c_gray);
    // The C cycle is 001 011 010 110 100: in binary 1 2 3 4 7; 7 stands for 5 and the
    // binary 5 (gray 111) is not a legal C code.
    hundreds = match hundreds {
        7 => 5,
        5 | 6 => return None,
        h => h,
    };
    let fives = gray_to_binary(five_gray);
    if fives & 1 == 1 {
        hundreds = 6 - hundreds;
    }
    // Code 0/1 (five hundreds 0, hundreds 1) is -1200 ft.
    Some((i32::from(fives) * 5 + i32::from(hundreds) - 13) * 100)
}

#[inline]
fn gray_to_binary(gray: u16) -> u16 {
    let mut b = gray;
    let mut shift = gray >> 1;
    while shift != 0 {
        b ^= shift;
        shift >>= 1;
    }
    b
}

/// A Mode A (4096) code: four octal digits A B C D packed one per nibble, so that
/// `format!("{:04x}", squawk.0)` prints "7700" for an emergency code.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Squawk(pub u16);

impl Squawk {
    /// From a 13-bit ID field (DF5/21, ES aircraft status); the X bit is ignored.
    pub fn from_id13(id13: u16) -> Self {
        let a = (bit(id13, A4) << 2) | (bit(id13, A2) << 1) | bit(id13, A1);
        let b = (bit(id13, B4) << 2) | (bit(id13, B2) << 1) | bit(id13, B1);
        let c = (bit(id13, C4) << 2) | (bit(id13, C2) << 1) | bit(id13, C1);
        let d = (bit(id13, D4) << 2) | (bit(id13, D2) << 1) | bit(id13, Q_BIT);
        Self((a << 12) | (b << 8) | (c << 4) | d)
    }

    /// The digits A, B, C, D (each 0-7).
    pub fn digits(self) -> [u8; 4] {
        [
            (self.0 >> 12) as u8 & 7,
            (self.0 >> 8) as u8 & 7,
            (self.0 >> 4) as u8 & 7,
            self.0 as u8 & 7,
        ]
    }
}

impl core::fmt::Display for Squawk {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:04x}", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Encodes feet as Gillham from the definition (independent of the decoder's tables).
    fn encode_gillham(feet: i32) -> u16 {
        let n = (feet + 1200) / 100; // 0 .. ; code 0 is -1200 ft
        let fives = (n / 5) as u16;
        let mut hundreds = (n % 5) as u16 + 1; // 1..5
        if fives & 1 == 1 {
            hundreds = 6 - hundreds;
        }
        let five_gray = fives ^ (fives >> 1);
        let c_seq = [0b001u16, 0b011, 0b010, 0b110, 0b100];
        let c = c_seq[usize::from(hundreds - 1)];
        let mut code = 0u16;
        let put = |code: &mut u16, v: u16, mask: u16| {
            if v != 0 {
                *code |= mask;
            }
        };
        put(&mut code, c & 4, C1);
        put(&mut code, c & 2, C2);
        put(&mut code, c & 1, C4);
        let order = [D2, D4, A1, A2, A4, B1, B2, B4];
        for (i, mask) in order.iter().enumerate() {
            put(&mut code, five_gray & (0x80 >> i), *mask);
        }
        code
    }

    #[test]
    fn gillham_round_trips_over_its_range() {
        for feet in (-1200..=126_700).step_by(100) {
            let code = encode_gillham(feet);
            assert_eq!(
                gillham_to_feet(code),
                Some(feet),
                "{feet} ft code {code:013b}"
            );
            assert_eq!(decode_ac13(code), Some(feet));
        }
    }

    #[test]
    fn q_bit_altitudes() {
        // DF4 2000171806A983 -> 36000 ft (the-1090mhz-riddle).
        let ac13 = 0x1718u16 & 0x1FFF;
        assert_eq!(decode_ac13(ac13), Some(36000));
        assert_eq!(decode_ac13(0), None);
        assert_eq!(decode_ac13(M_BIT | 5), None);
        // The lowest Q=1 code is -1000 ft.
        assert_eq!(decode_ac13(Q_BIT), Some(-1000));
        assert_eq!(decode_ac12(0x10), Some(-1000));
    }

    #[test]
    fn illegal_gillham_codes() {
        assert_eq!(gillham_to_feet(A1), None); // no C bit
        assert_eq!(gillham_to_feet(C1 | C2 | C4), None); // gray 111
        assert_eq!(gillham_to_feet(C1 | C4), None); // gray 101
    }

    #[test]
    fn squawk_digits() {
        // DF5 2A00516D492B80 -> 0356 (the-1090mhz-riddle).
        let id13 = (0x2A00_516Du32 & 0x1FFF) as u16;
        let s = Squawk::from_id13(id13);
        assert_eq!(s, Squawk(0x0356));
        assert_eq!(s.digits(), [0, 3, 5, 6]);
        let all = A4 | A2 | A1 | B4 | B2 | B1 | C4 | C2 | C1 | D4 | D2 | Q_BIT;
        assert_eq!(Squawk::from_id13(all), Squawk(0x7777));
    }
}
