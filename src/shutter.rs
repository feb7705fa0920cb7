//! The shutter: when a frame's samples are taken, in frames from the frame. The camera's
//! `[camera]` keys set it; the medium's motion blur and the renderer read it.

/// The shutter: open and close in frames from the frame, and the frame rate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shutter {
    pub open: f32,
    pub close: f32,
    pub fps: f32,
}

impl Shutter {
    /// The largest `|t|` of the shutter (frames).
    pub fn longest(&self) -> f32 {
        self.open.abs().max(self.close.abs())
    }

    /// The fraction of the shutter (in [0, 1)) of sample `index` of a pixel whose offset is
    /// `offset` (in [0, 1)): the radical inverse of `index` rotated by `offset`.
    pub fn fraction(index: u32, offset: f32) -> f32 {
        let u = (index.reverse_bits() as f64 / 4294967296.0) as f32 + offset;
        if u >= 1.0 { u - 1.0 } else { u }
    }

    /// The time (frames from the frame) at fraction `s` of the shutter.
    pub fn time(&self, s: f32) -> f32 {
        self.open + (self.close - self.open) * s
    }
}
