//! A pinhole camera looking from `eye` at `target`, with a vertical field of view and a box
//! pixel filter (uniform jitter inside each pixel).

use crate::check::{MAX_COORDINATE, check};
use anyhow::Result;
use glam::Vec3;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug)]
pub struct Camera {
    pub eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    /// tan(fov / 2) scaled per axis.
    half_w: f32,
    half_h: f32,
    pub width: u32,
    pub height: u32,
}

fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}
fn default_fov() -> f32 {
    40.0
}
pub(crate) fn default_resolution() -> [u32; 2] {
    [512, 512]
}

#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    #[serde(default = "default_up")]
    pub up: [f32; 3],
    /// Vertical field of view in degrees.
    #[serde(default = "default_fov")]
    pub fov: f32,
    #[serde(default = "default_resolution")]
    pub resolution: [u32; 2],
}

/// Images of more pixels than this are refused before the film is allocated, and
/// resolutions above `MAX_SIDE` as absurd (the largest image nulltrack reads, too).
use crate::files::image::{MAX_PIXELS, MAX_SIDE};

impl Camera {
    pub fn new(spec: &CameraSpec) -> Result<Camera> {
        let (eye, target, up) = (
            Vec3::from(spec.eye),
            Vec3::from(spec.target),
            Vec3::from(spec.up),
        );
        for (key, v) in [
            ("camera.eye", eye),
            ("camera.target", target),
            ("camera.up", up),
        ] {
            check(v.is_finite(), key, "finite", v)?;
        }
        for (key, v) in [("camera.eye", eye), ("camera.target", target)] {
            check(
                v.abs().max_element() <= MAX_COORDINATE,
                key,
                "within 1e7 of the origin (float positions are too coarse beyond)",
                v,
            )?;
        }
        let view = target - eye;
        check(
            view.length() > 1e-6,
            "camera.target",
            "different from camera.eye",
            spec.target,
        )?;
        let forward = view.normalize();
        check(
            up.length() > 1e-6 && up.normalize().cross(forward).length() > 1e-4,
            "camera.up",
            "not parallel to the view direction",
            spec.up,
        )?;
        check(
            spec.fov > 0.0 && spec.fov < 180.0,
            "camera.fov",
            "between 0 and 180 degrees",
            spec.fov,
        )?;
        let [w, h] = spec.resolution;
        check(
            w > 0 && h > 0,
            "camera.resolution",
            "at least 1x1",
            spec.resolution,
        )?;
        check(
            w as usize <= MAX_SIDE && h as usize <= MAX_SIDE,
            "camera.resolution",
            "at most 32768 on each axis",
            spec.resolution,
        )?;
        // The film holds 56 bytes a pixel.
        check(
            w as u64 * h as u64 <= MAX_PIXELS,
            "camera.resolution",
            "at most 67M pixels in all (8192x8192; the film needs 56 bytes a pixel)",
            spec.resolution,
        )?;
        let right = forward.cross(up).normalize();
        let up = right.cross(forward);
        let half_h = (spec.fov.to_radians() * 0.5).tan();
        Ok(Camera {
            eye,
            forward,
            right,
            up,
            half_w: half_h * w as f32 / h as f32,
            half_h,
            width: w,
            height: h,
        })
    }

    /// The unit direction through the film position (x + u, y + v), y growing downwards.
    pub fn ray_dir(&self, x: u32, y: u32, u: f32, v: f32) -> Vec3 {
        let sx = (2.0 * (x as f32 + u) / self.width as f32 - 1.0) * self.half_w;
        let sy = (1.0 - 2.0 * (y as f32 + v) / self.height as f32) * self.half_h;
        (self.forward + sx * self.right + sy * self.up).normalize()
    }
}
