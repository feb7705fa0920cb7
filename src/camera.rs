//! A pinhole camera looking from `eye` at `target`, with a vertical field of view and a box
//! pixel filter (uniform jitter inside each pixel), and the `[camera]` keys that also set the
//! shutter ([`crate::shutter`]), when a frame's samples are taken.
//!
//! A sample's time is drawn only where something moves (`[motion]`, `camera.close`): without
//! either, `shutter` and `fps` change nothing. Times are stratified per pixel, and the other
//! random numbers of a path are those of a still render: under the Sobol sequence
//! (`render.sampler`, `rng`) a sample's time is a dimension of the sequence kept for it; with
//! independent numbers, sample `i` of a pixel (counted over all passes) takes the radical
//! inverse of `i` in base 2, rotated by an offset drawn once per pixel, so every prefix of a
//! pixel's samples (every pass) spreads over the whole shutter.

use crate::check::{MAX_COORDINATE, check};
use crate::shutter::Shutter;
use anyhow::Result;
use glam::Vec3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug)]
pub struct Camera {
    /// Where it is (at shutter open, if it moves).
    open: Pose,
    /// Where it is at shutter close, if it moves.
    close: Option<Pose>,
    /// `camera.up`.
    up_hint: Vec3,
    /// tan(fov / 2) scaled per axis.
    half_w: f32,
    half_h: f32,
    pub width: u32,
    pub height: u32,
}

/// An eye, its target and its orthonormal view frame.
#[derive(Clone, Copy, Debug)]
struct Pose {
    eye: Vec3,
    target: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
}

impl Pose {
    fn new(eye: Vec3, target: Vec3, up: Vec3) -> Pose {
        let forward = (target - eye).normalize();
        let right = forward.cross(up).normalize();
        Pose {
            eye,
            target,
            forward,
            right,
            up: right.cross(forward),
        }
    }
}

/// The smallest length of `a + s (b - a)` for `s` in [0, 1].
fn smallest_between(a: Vec3, b: Vec3) -> f32 {
    let d = b - a;
    let s = if d.length_squared() > 0.0 {
        (-a.dot(d) / d.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + s * d).length()
}

/// `[camera.close]`: the camera at shutter close, where it moves over the shutter (`eye` and
/// `target` of `[camera]` are then its pose at shutter open).
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CloseSpec {
    /// The eye at shutter close, in world units.
    pub eye: [f32; 3],
    /// The point looked at at shutter close, in world units.
    pub target: [f32; 3],
}

defaults! {
    /// Blender's default shutter: half a frame, centred on the frame (the field is `None`
    /// where a scene does not write it, so that a written scene names only what it chose).
    SHUTTER: Option<[f32; 2]> = Some([-0.25, 0.25]);
    FPS: Option<f32> = Some(24.0);
    UP: [f32; 3] = [0.0, 1.0, 0.0];
    FOV: f32 = 40.0;
    pub RESOLUTION: [u32; 2] = [512, 512];
}
/// Shutters longer than this many frames from the frame are refused.
const MAX_SHUTTER: f32 = 1000.0;

/// `[camera]`: a pinhole camera looking from `eye` at `target`, and its shutter.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Where the camera is, in world units (at shutter open, where it moves).
    pub eye: [f32; 3],
    /// The point it looks at, in world units.
    pub target: [f32; 3],
    /// The direction that is up in the image (Blender's files are Z-up: `[0, 0, 1]`).
    #[serde(default = "default::UP")]
    pub up: [f32; 3],
    /// Vertical field of view, in degrees.
    #[serde(default = "default::FOV")]
    pub fov: f32,
    /// Image width and height, in pixels.
    #[serde(default = "default::RESOLUTION")]
    pub resolution: [u32; 2],
    /// Shutter open and close, in frames from the frame (Blender's by default: half a frame,
    /// centred on the frame). Read only where something moves (`[motion]`, `[camera.close]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(default = "default::SHUTTER")]
    pub shutter: Option<[f32; 2]>,
    /// Frames per second, which turn the shutter's frames into seconds for velocities.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(default = "default::FPS")]
    pub fps: Option<f32>,
    /// The camera at shutter close, where it moves (`[camera.close]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub close: Option<CloseSpec>,
}

impl CameraSpec {
    /// The shutter: `shutter` and `fps`, or Blender's defaults.
    pub fn shutter(&self) -> Shutter {
        let [open, close] = self.shutter.or(SHUTTER).expect("a default");
        Shutter {
            open,
            close,
            fps: self.fps.or(FPS).expect("a default"),
        }
    }
}

/// Images of more pixels than this are refused before the film is allocated, and
/// resolutions above `MAX_SIDE` as absurd (the largest image nulltrack reads, too).
use crate::files::image::{MAX_PIXELS, MAX_SIDE};

impl Camera {
    pub fn new(spec: &CameraSpec) -> Result<Camera> {
        let up = Vec3::from(spec.up);
        check(up.is_finite(), "camera.up", "finite", up)?;
        let open = Camera::pose(spec.eye, spec.target, up, "camera")?;
        let close = spec
            .close
            .as_ref()
            .map(|c| Camera::pose(c.eye, c.target, up, "camera.close"))
            .transpose()?;
        if let Some(c) = &close {
            // Every pose between the two must be one too: the view `target - eye` (linear in
            // the shutter's fraction) never vanishes nor turns parallel to `up`.
            let (a, b) = (open.target - open.eye, c.target - c.eye);
            let n = up.normalize();
            let longest = a.length().max(b.length());
            check(
                smallest_between(a, b) > 1e-6 * longest.max(1.0)
                    && smallest_between(n.cross(a), n.cross(b)) > 1e-4 * longest,
                "camera.close",
                "a pose whose view, moving from camera.eye -> camera.target to this one's, \
                 never shrinks to nothing nor turns parallel to camera.up",
                (c.eye, c.target),
            )?;
        }
        if let Some(s) = spec.shutter {
            check(
                s.iter().all(|t| t.is_finite() && t.abs() <= MAX_SHUTTER) && s[0] <= s[1],
                "camera.shutter",
                "[open, close] in frames from the frame, open <= close, within 1000 frames",
                s,
            )?;
        }
        if let Some(fps) = spec.fps {
            check(
                fps.is_finite() && fps > 0.0 && fps <= 1e6,
                "camera.fps",
                "a frame rate above 0 (at most 1e6)",
                fps,
            )?;
        }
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
        // The film holds 64 bytes a pixel, more with layers (`film::layers`).
        check(
            w as u64 * h as u64 <= MAX_PIXELS,
            "camera.resolution",
            "at most 67M pixels in all (8192x8192; the film needs 64 bytes a pixel)",
            spec.resolution,
        )?;
        let half_h = (spec.fov.to_radians() * 0.5).tan();
        Ok(Camera {
            open,
            close,
            up_hint: up,
            half_w: half_h * w as f32 / h as f32,
            half_h,
            width: w,
            height: h,
        })
    }

    /// The pose of `eye`, `target` (keys under `table`), checked.
    fn pose(eye: [f32; 3], target: [f32; 3], up: Vec3, table: &str) -> Result<Pose> {
        let (eye, target) = (Vec3::from(eye), Vec3::from(target));
        for (key, v) in [("eye", eye), ("target", target)] {
            let key = format!("{table}.{key}");
            check(v.is_finite(), &key, "finite", v)?;
            check(
                v.abs().max_element() <= MAX_COORDINATE,
                &key,
                "within 1e7 of the origin (float positions are too coarse beyond)",
                v,
            )?;
        }
        let view = target - eye;
        check(
            view.length() > 1e-6,
            &format!("{table}.target"),
            &format!("different from {table}.eye"),
            target,
        )?;
        check(
            up.length() > 1e-6 && up.normalize().cross(view.normalize()).length() > 1e-4,
            "camera.up",
            "not parallel to the view direction",
            up,
        )?;
        Ok(Pose::new(eye, target, up))
    }

    /// Whether the camera moves over the shutter.
    pub fn moves(&self) -> bool {
        self.close.is_some()
    }

    /// The ray through the film position (x + u, y + v), y growing downwards, at fraction `s`
    /// of the shutter: its origin and unit direction.
    pub fn ray(&self, x: u32, y: u32, u: f32, v: f32, s: f32) -> (Vec3, Vec3) {
        let pose = match &self.close {
            None => self.open,
            Some(c) => {
                let o = &self.open;
                Pose::new(
                    o.eye.lerp(c.eye, s),
                    o.target.lerp(c.target, s),
                    self.up_hint,
                )
            }
        };
        let sx = (2.0 * (x as f32 + u) / self.width as f32 - 1.0) * self.half_w;
        let sy = (1.0 - 2.0 * (y as f32 + v) / self.height as f32) * self.half_h;
        let d = (pose.forward + sx * pose.right + sy * pose.up).normalize();
        (pose.eye, d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_rays_span_the_field_of_view() {
        let spec: CameraSpec = toml::from_str(
            "eye = [0, 0, 0]\ntarget = [0, 0, -3]\nup = [0, 1, 0]\nfov = 60.0\nresolution = [200, 100]",
        )
        .unwrap();
        let cam = Camera::new(&spec).unwrap();
        let dir = |x, y| cam.ray(x, y, 0.0, 0.0, 0.0).1;
        let forward = Vec3::NEG_Z;
        let centre = dir(100, 50);
        assert!(centre.abs_diff_eq(forward, 1e-6));
        // Top edge: half the vertical field of view; right edge: by the aspect ratio.
        let top = dir(100, 0);
        assert!((top.angle_between(forward).to_degrees() - 30.0).abs() < 1e-3 && top.y > 0.0);
        let right = dir(200, 50);
        let expected = (2.0 * 30f32.to_radians().tan()).atan().to_degrees();
        assert!(
            (right.angle_between(forward).to_degrees() - expected).abs() < 1e-3 && right.x > 0.0
        );
    }

    /// A camera with `camera.close` is at its open pose at the shutter's start, at its close
    /// pose at the end, and between them (eye and target interpolated) halfway.
    #[test]
    fn a_moving_camera_goes_from_its_open_pose_to_its_close_pose() {
        let spec: CameraSpec = toml::from_str(
            "eye = [0, 0, 0]\ntarget = [0, 0, -3]\nup = [0, 1, 0]\nresolution = [9, 9]\n\
             close = { eye = [2, 0, 0], target = [2, 0, -3] }",
        )
        .unwrap();
        let cam = Camera::new(&spec).unwrap();
        assert!(cam.moves());
        for (s, eye) in [(0.0, 0.0), (0.5, 1.0), (1.0, 2.0)] {
            let (o, d) = cam.ray(4, 4, 0.5, 0.5, s);
            assert!(o.abs_diff_eq(Vec3::new(eye, 0.0, 0.0), 1e-6), "{s}: {o}");
            assert!(d.abs_diff_eq(Vec3::NEG_Z, 1e-6), "{s}: {d}");
        }
        // Turning: the target swings from -z to +x, halfway the view is along their mean.
        let spec: CameraSpec = toml::from_str(
            "eye = [0, 0, 0]\ntarget = [0, 0, -1]\nup = [0, 1, 0]\nresolution = [9, 9]\n\
             close = { eye = [0, 0, 0], target = [1, 0, 0] }",
        )
        .unwrap();
        let d = Camera::new(&spec).unwrap().ray(4, 4, 0.5, 0.5, 0.5).1;
        assert!(
            d.abs_diff_eq(Vec3::new(1.0, 0.0, -1.0).normalize(), 1e-6),
            "{d}"
        );
    }
}
