//! nulltrack: a volume renderer that renders OpenVDB grids combined with procedural noise
//! without baking them, by progressive null tracking.

pub mod bench;
pub mod info;
pub mod output;
pub mod rng;
pub mod vdb;
