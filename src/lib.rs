//! nulltrack: a volume renderer that renders OpenVDB grids combined with procedural noise
//! without baking them, by progressive null tracking.

pub mod bbox;
pub mod bench;
pub mod blackbody;
pub mod camera;
pub mod chart;
pub mod check;
pub mod compare;
pub mod converge;
pub mod emission;
pub mod envmap;
pub mod export;
pub mod field;
pub mod film;
pub mod image;
pub mod info;
pub mod integrator;
pub mod light;
pub mod majorant;
pub mod medium;
pub mod output;
pub mod partial;
pub mod phase;
pub mod quadrature;
pub mod render;
pub mod rng;
pub mod scene;
pub mod tracking;
pub mod vdb;
