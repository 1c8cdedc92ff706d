//! trajair-core: the heap-free heart of the trajair-edge appliance.
//!
//! Data flows one way through the modules below:
//! bytes -> [`framing`] -> frames -> [`modes`] / [`uat`] / [`gdl90`] -> messages
//! -> [`tracks`] (with [`cpr`]) -> position fixes -> [`frame`] / [`resample`] -> scenes
//! (+ [`metar`] wind) -> [`model`] (built from [`kernels`]) -> predictions; [`link`] carries
//! them from the firmware to the host.
//!
//! `#![no_std]`, no `alloc`: every capacity is a const or a generic parameter, and no
//! input byte can reach a panic.
#![no_std]
#![forbid(unsafe_op_in_unsafe_fn)]

#[cfg(any(test, feature = "std"))]
extern crate std;

pub mod cpr;
pub mod frame;
pub mod framing;
pub mod gdl90;
pub mod kernels;
pub mod link;
pub mod metar;
pub mod model;
pub mod modes;
pub mod protocol;
pub mod resample;
pub mod scene;
pub mod tracks;
pub mod uat;
