//! The scene made for a bare `.vdb` file (`render FILE.vdb`): its density framed and lit, a
//! pyro cache as fire, a colour grid as the albedo.

use super::{CameraSpec, EmissionSpec, EnvironmentSpec, MajorantSpec, MediumSpec, RenderSpec};
use super::{MotionSpec, SceneFile, SunSpec};
use crate::field::spec::GraphSpec;
use crate::medium::emission::Look;
use crate::medium::motion::VelocityUnit;
use anyhow::{Result, bail};
use std::path::Path;

/// Which axis is up in an auto-framed scene (Blender's files are Z-up).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Up {
    Y,
    Z,
}

impl std::str::FromStr for Up {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Up, String> {
        match s {
            "y" | "Y" => Ok(Up::Y),
            "z" | "Z" => Ok(Up::Z),
            _ => Err(format!("'{s}': expected y or z")),
        }
    }
}

/// The grid names pyro solvers give temperature (Blender, Houdini; older Houdini `heat`) and
/// burning fuel, in order of preference.
const TEMPERATURE_GRIDS: [&str; 3] = ["temperature", "heat", "temp"];
const FLAME_GRIDS: [&str; 3] = ["flame", "fire", "burn"];
/// Blender's smoke colour as Mantaflow writes it: one float grid per channel.
const SPLIT_COLOR_GRIDS: [&str; 3] = ["color_r", "color_g", "color_b"];
/// Colour grids (vec3): Blender's smoke colour, Houdini's `Cd`.
const COLOR_GRIDS: [&str; 3] = ["color", "Cd", "colour"];
/// Velocity grids (vec3): Blender's, Houdini's, and the short name.
const VELOCITY_GRIDS: [&str; 3] = ["velocity", "vel", "v"];

/// A scene made for a bare `.vdb` file: its density grid (`grid`, else `density`, else the
/// first float fog volume), framed by the camera, lit by a default sun and sky; a pyro file
/// (a temperature or flame grid beside the density) becomes a fire: blackbody emission from
/// the temperature (kelvin = 1000 x the grid's value, Principled Volume's default, unless
/// the grid already reads above 100), else the flame grid times an orange, darker smoke
/// and a darker sky; a vec3 colour grid (`color`, `Cd`), or Blender's `color_r/g/b` grids,
/// becomes the albedo, channel by channel. `up` where given, else z for a file Blender wrote
/// (its Mantaflow cache's grid metadata, or a creator naming Blender), else y; a file Blender
/// wrote emits in Blender's look (`emission.look`). With `motion_blur`, the velocity grid
/// (`velocity`, `vel`, `v`) blurs the medium over Blender's default shutter (see
/// `velocity_of`). Also returns a sentence saying what it chose.
pub fn scene_for_vdb(
    path: &Path,
    grid: Option<&str>,
    up: Option<Up>,
    motion_blur: bool,
) -> Result<(SceneFile, String)> {
    framed(path, grid, up, motion_blur, None)
}

/// The same for a file placed in the scene by `placement` (a USD prim's transform): its vdb
/// nodes translated, rotated and scaled by it, the camera framing the placed grid, the
/// density scale the file's own (a volume scaled up is optically thicker, as in other
/// renderers). An error if `placement` shears.
pub(super) fn scene_for_vdb_placed(
    path: &Path,
    grid: Option<&str>,
    up: Option<Up>,
    placement: glam::Mat4,
) -> Result<(SceneFile, String)> {
    framed(path, grid, up, false, Some(placement))
}

fn framed(
    path: &Path,
    grid: Option<&str>,
    up: Option<Up>,
    motion_blur: bool,
    placement: Option<glam::Mat4>,
) -> Result<(SceneFile, String)> {
    let vdb = crate::vdb::VdbFile::open(path)?;
    let info = vdb.info()?;
    let blender = written_by_blender(&info);
    let up = up.unwrap_or(if blender { Up::Z } else { Up::Y });
    let chosen = match grid {
        Some(name) => info.grids.iter().find(|g| g.name == name),
        None => info
            .grids
            .iter()
            .find(|g| g.name == "density" && g.is_scalar())
            .or_else(|| {
                info.grids
                    .iter()
                    .find(|g| g.is_scalar() && g.grid_class != "level set" && !g.empty)
            }),
    };
    let Some(g) = chosen else {
        let names: Vec<&str> = info.grids.iter().map(|g| g.name.as_str()).collect();
        match grid {
            Some(name) => bail!(
                "{}: no grid named '{name}'; the file has: {}",
                path.display(),
                names.join(", ")
            ),
            None => bail!(
                "{}: no float or double fog volume to render (grids: {}); choose one with --grid",
                path.display(),
                names.join(", ")
            ),
        }
    };
    if g.empty {
        bail!("{}: grid '{}' is empty", path.display(), g.name);
    }
    if g.has_range && g.range.max <= 0.0 {
        bail!(
            "{}: grid '{}' has no positive values (range {} .. {}): nothing to render as a density",
            path.display(),
            g.name,
            g.range.min,
            g.range.max
        );
    }
    // Frame what has density, not the active box (a grid stored dense holds its smoke in a
    // part of it).
    let (lo, hi) = g.world_bounds();
    let (lo, hi) = vdb
        .scalar_grid(&g.name)?
        .positive_bounds(lo, hi)?
        .unwrap_or((lo, hi));
    let own_extent = hi - lo;
    let placed = match placement {
        Some(m) => {
            let m = glam::Affine3A::from_mat4(m);
            let Some(p) = crate::field::warp::placement_of(m) else {
                bail!(
                    "{}: its transform shears or is not finite ({m:?}); nulltrack places a grid \
                     by a translate, a rotate and a scale",
                    path.display()
                );
            };
            let placed = crate::bbox::Aabb::new(lo, hi).transformed(&m);
            Some((p, placed.min, placed.max))
        }
        None => None,
    };
    let (lo, hi) = placed.map_or((lo, hi), |(_, lo, hi)| (lo, hi));
    let far = lo.abs().max(hi.abs()).max_element();
    if far.is_nan() || far > crate::check::MAX_COORDINATE {
        bail!(
            "{}: grid '{}' lies {far:e} scene units from the origin (its box is {lo:?} .. {hi:?}): \
             beyond 1e7, float positions are too coarse to render; check its transform (voxel size)",
            path.display(),
            g.name
        );
    }
    let (center, extent) = ((lo + hi) * 0.5, hi - lo);
    let fov: f32 = 35.0;
    let distance = 0.5 * extent.length() / (fov.to_radians() * 0.5).sin() * 1.05;
    // A key light from the camera's right and above, so that the asset's form shows in its
    // shadows, under a darker, bluer sky.
    let (view, up_v, sun) = match up {
        Up::Z => (
            glam::Vec3::new(0.35, -1.0, 0.3),
            [0.0, 0.0, 1.0],
            [-1.0, -0.05, -0.7],
        ),
        Up::Y => (
            glam::Vec3::new(0.35, 0.3, 1.0),
            [0.0, 1.0, 0.0],
            [-1.0, -0.7, 0.05],
        ),
    };
    let eye = center + view.normalize() * distance;
    let max_value = if g.has_range && g.range.max > 0.0 {
        g.range.max as f32
    } else {
        1.0
    };
    let file = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let mut density = single_vdb_graph(&file, &g.name)?;
    let find = |names: &[&str]| {
        names.iter().find_map(|n| {
            info.grids
                .iter()
                .find(|x| x.name == *n && x.is_scalar() && !x.empty && x.name != g.name)
        })
    };
    let mut chose = format!("grid '{}' as the density", g.name);
    chose += match (up, blender) {
        (Up::Z, true) => ", z up (Blender wrote it)",
        (Up::Z, false) => ", z up",
        (Up::Y, _) => ", y up",
    };
    // A vdb node reading `grid` (channel `component` of a vec3 grid) times `scale`.
    let mut add_node =
        |grid: &crate::vdb::GridInfo, component: &str, scale: f32| -> Result<String> {
            let node = format!("{}{component}_grid", grid.name);
            let channel = match component {
                "" => String::new(),
                c => format!("component = \"{c}\"\n"),
            };
            let spec = toml::from_str(&format!(
                "kind = \"vdb\"\nfile = {}\ngrid = {}\n{channel}value_scale = {scale}\n",
                toml::Value::String(file.to_string_lossy().into_owned()),
                toml::Value::String(grid.name.clone()),
            ))?;
            density.nodes.insert(node.clone(), spec);
            Ok(node)
        };
    let colour = COLOR_GRIDS.iter().find_map(|n| {
        info.grids
            .iter()
            .find(|x| x.name == *n && x.is_vec3() && !x.empty)
    });
    // Blender's smoke colour as three float grids (`color_r`, `color_g`, `color_b`).
    let split = SPLIT_COLOR_GRIDS.map(|n| find(&[n]));
    let albedo = match (colour, split) {
        (Some(c), _) => {
            chose += &format!(
                ", '{}' as the albedo (its channels clamped to [0, 1])",
                c.name
            );
            let mut channel = |ch| add_node(c, ch, 1.0).map(crate::medium::emission::Input::Node);
            Some([channel("r")?, channel("g")?, channel("b")?])
        }
        (None, [Some(r), Some(g), Some(b)]) => {
            chose += ", 'color_r', 'color_g', 'color_b' as the albedo (clamped to [0, 1])";
            let mut channel = |c| add_node(c, "", 1.0).map(crate::medium::emission::Input::Node);
            Some([channel(r)?, channel(g)?, channel(b)?])
        }
        _ => None,
    };
    let emission = if let Some(t) = find(&TEMPERATURE_GRIDS) {
        let scale = if t.has_range && t.range.max > 100.0 {
            1.0
        } else {
            1000.0
        };
        chose += &format!(
            ", '{}' as the temperature of blackbody emission (kelvin = {scale} x value{}, \
             emitted as sigma_a * Le)",
            t.name,
            if blender { ", in Blender's look" } else { "" }
        );
        Some(EmissionSpec {
            temperature: Some(crate::medium::emission::Input::Node(add_node(
                t, "", scale,
            )?)),
            look: if blender {
                Look::Blender
            } else {
                Look::Interpolated
            },
            ..EmissionSpec::flame()
        })
    } else if let Some(f) = find(&FLAME_GRIDS) {
        chose += &format!(
            ", '{}' as the strength of an orange emission (emitted as sigma_a * Le)",
            f.name
        );
        Some(EmissionSpec {
            strength: crate::medium::emission::Input::Node(add_node(f, "", 1.0)?),
            ..EmissionSpec::flame()
        })
    } else {
        None
    };
    // Fire reads against a darker sky and dark, absorbing smoke (its soot).
    let (light, grey) = match emission {
        Some(_) => {
            chose += "; a darker sky and sun and smoke of albedo 0.6 so the fire reads";
            (0.25, MediumSpec::grey(0.6))
        }
        None => (1.0, crate::medium::ALBEDO),
    };
    let albedo = albedo.unwrap_or(grey);
    let motion = if motion_blur {
        let (v, scale, unit) = velocity_of(&info, blender, path)?;
        chose += &format!("; '{}' ({}) as the velocity, {unit}", v.name, v.grid_class);
        let mut axis = |c| add_node(v, c, 1.0).map(crate::medium::emission::Input::Node);
        Some(MotionSpec {
            velocity: [axis("x")?, axis("y")?, axis("z")?],
            velocity_scale: scale,
            velocity_unit: VelocityUnit::Second,
            steps: 2,
        })
    } else {
        None
    };
    if let Some(((translate, rotate, scale), _, _)) = placed {
        for node in density.nodes.values_mut() {
            if let crate::field::spec::NodeSpec::Vdb(v) = node {
                (v.translate, v.rotate, v.scale) = (translate, rotate, scale);
            }
        }
    }
    let scene = SceneFile {
        camera: CameraSpec {
            eye: eye.to_array(),
            target: center.to_array(),
            up: up_v,
            fov,
            resolution: crate::camera::RESOLUTION,
            shutter: None,
            fps: None,
            close: None,
        },
        sun: Some(SunSpec {
            direction: sun,
            irradiance: [4.0 * light, 3.8 * light, 3.4 * light],
            angular_radius: 0.0,
        }),
        environment: Some(EnvironmentSpec::constant([
            0.08 * light,
            0.11 * light,
            0.18 * light,
        ])),
        medium: MediumSpec {
            density_scale: 60.0 / (max_value * own_extent.max_element()),
            extinction: [1.0; 3],
            albedo,
            g: 0.3,
        },
        emission,
        motion,
        film: Default::default(),
        // The fast default: a progressive grid, which for a VDB starts from its tree's range.
        render: RenderSpec {
            majorant: MajorantSpec::grid(crate::majorant::spec::Source::Progressive(
                Default::default(),
            )),
            ..RenderSpec::default()
        },
        density,
    };
    Ok((scene, chose))
}

/// The velocity grid of a file (the first vec3 grid named `velocity`, `vel` or `v`), the
/// velocity scale that makes it scene units per second, and a phrase saying so. Blender's
/// Mantaflow writes velocity in voxels per second (measured: the 64- and 128-cube caches of
/// one plume agree in speed only once each is multiplied by its voxel size, 0.48 and 0.41
/// m/s upwards on average where the smoke is dense), so a file Blender wrote takes its voxel
/// size as the scale; others (Houdini's `vel`) are scene units per second.
fn velocity_of<'i>(
    info: &'i crate::vdb::FileInfo,
    blender: bool,
    path: &Path,
) -> Result<(&'i crate::vdb::GridInfo, f32, String)> {
    let found = VELOCITY_GRIDS
        .iter()
        .find_map(|n| info.grids.iter().find(|g| g.name == *n && g.is_vec3()));
    let Some(v) = found else {
        let names: Vec<String> = info
            .grids
            .iter()
            .map(|g| format!("{} ({})", g.name, g.value_type))
            .collect();
        bail!(
            "{}: --motion-blur needs a vec3 velocity grid named velocity, vel or v; the file has: {}",
            path.display(),
            names.join(", ")
        );
    };
    if blender {
        let h = v.voxel_size.x as f32;
        Ok((
            v,
            h,
            format!("in voxels per second (Mantaflow's unit: velocity_scale = the voxel size {h})"),
        ))
    } else {
        Ok((v, 1.0, "in scene units per second".into()))
    }
}

/// Whether Blender wrote the file: a creator naming it, or the grid metadata its Mantaflow
/// caches carry (`file_base_resolution`, which OpenVDB itself never writes).
fn written_by_blender(info: &crate::vdb::FileInfo) -> bool {
    let names_blender = |m: &[crate::vdb::MetaEntry]| {
        m.iter()
            .any(|e| e.key == "creator" && e.value.to_lowercase().contains("blender"))
    };
    names_blender(&info.metadata)
        || info.grids.iter().any(|g| {
            names_blender(&g.metadata) || g.metadata.iter().any(|e| e.key == "file_base_resolution")
        })
}

/// A density graph of one VDB grid, read as is.
pub fn single_vdb_graph(file: &Path, grid: &str) -> Result<GraphSpec> {
    Ok(toml::from_str::<GraphSpec>(&format!(
        "output = \"density\"\n[nodes.density]\nkind = \"vdb\"\nfile = {}\ngrid = {}\n",
        toml::Value::String(file.to_string_lossy().into_owned()),
        toml::Value::String(grid.to_string())
    ))?)
}
