//! weft's lab, beside the baker: the benchmark (`bench`), speed-against-accuracy charts
//! (`chart`, and `drape_chart`: every preset's drape against its bending length), stability maps (`stability`) and the textile tests a fabric lab runs (`textile`:
//! cantilever, Cusick drape, Kawabata bending and shear). The analytic references they measure
//! against live in `weft_core::references`, so the core's own tests use them too.

pub mod bench;
pub mod chart;
pub mod drape_chart;
pub mod stability;
pub mod textile;
