//! Measurement: benchmarks (each against its baseline in the same run), convergence runs of
//! several methods, image comparison, charts and deterministic quadrature.

pub mod bench;
pub mod chart;
pub mod compare;
pub mod converge;
pub mod quadrature;
pub mod report;
