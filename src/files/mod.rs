//! Files on disk: images (EXR with variance and integer channels, PNG previews) and atomic
//! writes (a temporary file, then a rename).

pub mod atomic;
pub mod image;
