//! Integer kernels of the int8 TrajAirNet (TFLite int8 scheme, single-rounding
//! requantisation; `docs/model-format.md` section 4 is the specification they follow).
//!
//! One module per operation, each stating its integer semantics at its top. Every kernel is
//! exact integer arithmetic, so the paths of [`gemm`] (portable; x86 AVX2, AVX-VNNI,
//! AVX-512 VNNI; AArch64 NEON and NEON + `sdot`; Cortex-M4 DSP) and the row kernels of
//! [`requant`] (scalar, AVX2, NEON) give bit-identical results (the sums cannot overflow i32
//! within the model's capacities).
pub mod activation;
pub mod conv1d;
pub mod gemm;
pub mod requant;
pub mod softmax;
pub mod verlet;
