//! nulltrack: a volume renderer that renders OpenVDB grids combined with procedural noise
//! without baking them, by progressive null tracking.
//!
//! The modules from the ground up: each imports only those declared before it (a test in
//! tests/docs.rs reads the imports and holds this true).
//! - `keys`, `bbox`, `check`, `rng`, `shutter`, `files`: scene keys' named defaults, boxes and
//!   intervals, errors that name a key, random numbers, the shutter's times, images on disk
//!   and atomic writes;
//! - `vdb`: the OpenVDB bridge (the only C++), with `info` and `export`;
//! - `field`: the density graph (grids, noise, arithmetic, shapes, warps) and baking;
//! - `medium`: sigma_t, albedo, emission (blackbody), the phase function and motion blur over
//!   the graph;
//! - `tracking`: majorant segments, the estimators and the one tracking driver;
//! - `majorant`: majorants as segments along a ray, and the progressive learner;
//! - `camera`, `light`: the pinhole camera (and the keys of its shutter), the sun and the
//!   environment (HDR maps);
//! - `film`: the pixels' sums, and the layers beside the beauty (alpha, light layers, albedo,
//!   depth) with the `[film]` keys;
//! - `scene`: the scene file, parsed and validated in one place, and the scenes made for a bare
//!   VDB file or a USD stage;
//! - `render`: the integrator and the pass driver;
//! - `job`: what a render runs: which passes, frames, resume, warm starts, where it writes,
//!   partial renders that merge exactly (farm work), the live preview;
//! - `measure`: benchmarks, convergence runs, image comparison, charts, quadrature.

#[macro_use]
mod keys;

pub mod bbox;
pub mod check;
pub mod files;
pub mod rng;
pub mod shutter;

pub mod vdb;

pub mod field;
pub mod medium;

pub mod tracking;

pub mod majorant;

pub mod camera;
pub mod film;
pub mod light;

pub mod scene;

pub mod render;

pub mod job;

pub mod measure;
