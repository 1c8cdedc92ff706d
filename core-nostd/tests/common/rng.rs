//! The tests' one seeded generator (xorshift64*, Vigna 2016), so every fuzz corpus and
//! random model is the same on every run and machine. Fuzz tests include this file alone
//! (`#[path = "common/rng.rs"]`), without the float model of `common`.
#![allow(dead_code)]

pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
    pub fn byte(&mut self) -> u8 {
        self.next_u64() as u8
    }
    /// Any f64 bit pattern (NaNs, infinities and subnormals included).
    pub fn f64_bits(&mut self) -> f64 {
        f64::from_bits(self.next_u64())
    }
    /// Any f32 bit pattern.
    pub fn f32_bits(&mut self) -> f32 {
        f32::from_bits(self.next_u64() as u32)
    }
    /// `Some(f(self))` or `None`, each half the time.
    pub fn opt<T>(&mut self, f: impl FnOnce(&mut Self) -> T) -> Option<T> {
        if self.next_u64() & 1 == 0 {
            Some(f(self))
        } else {
            None
        }
    }
}

