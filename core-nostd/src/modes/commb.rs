//! Comm-B registers carried in the 56-bit MB field of DF20/21 (ICAO Doc 9871 Appendix A,
//! Tables A-2-16 BDS 1,0, A-2-32 BDS 2,0, A-2-64 BDS 4,0, A-2-80 BDS 5,0, A-2-96 BDS 6,0).
//!
//! A DF20/21 reply does not say which register it carries: only BDS 1,0 and 2,0 announce
//! themselves in their first byte. The register decoders below read the layout they are
//! given; choosing the register (pyModeS's "BDS inference" heuristics) is not done here.
