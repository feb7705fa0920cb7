//! What a render runs, and the farm's partial renders.

pub mod partial;
