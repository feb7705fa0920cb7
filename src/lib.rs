//! nulltrack: a volume renderer that renders OpenVDB grids combined with procedural noise
//! without baking them, by progressive null tracking.

pub mod bbox;
pub mod bench;
pub mod field;
pub mod info;
pub mod output;
pub mod rng;
pub mod scene;
pub mod vdb;
