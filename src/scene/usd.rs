//! A USD stage as a scene (`render FILE.usda|usdc|usdz`): its first volume (a `UsdVolVolume`
//! prim, `def Volume`) whose `field:` relationships point at `OpenVDBAsset` prims (a file, a
//! field name, a field index), framed and lit as a bare `.vdb` file is ([`scene_for_vdb`](super::scene_for_vdb)),
//! placed by the prim's world transform, seen through the stage's first camera if it has one
//! (else framed), with the stage's up axis. Read by the `openusd` crate (Rust, usda, usdc
//! and usdz, with composition).

use super::SceneFile;
use super::for_vdb::{Up, scene_for_vdb_placed};
use anyhow::{Context, Result, bail};
use glam::{DMat4, Vec3};
use openusd::schemas::geom::{self, Imageable, Xformable};
use openusd::schemas::vol::{self, FieldAsset};
use openusd::usd::{self, SchemaBase};
use openusd::{sdf, tf};
use std::path::{Path, PathBuf};

/// Whether `path` names a USD stage (by its extension).
pub fn is_usd(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| ["usd", "usda", "usdc", "usdz"].contains(&e.to_ascii_lowercase().as_str()))
}

/// Any prim, seen as transformable: its `xformOpOrder` composed (none: the identity).
struct AnyXformable(usd::Prim);

impl SchemaBase for AnyXformable {
    const KIND: usd::SchemaKind = usd::SchemaKind::ConcreteTyped;
    fn prim(&self) -> &usd::Prim {
        &self.0
    }
}
impl Imageable for AnyXformable {}
impl Xformable for AnyXformable {}

/// A USD row-vector matrix as a column-vector one.
fn column(m: openusd::gf::Matrix4d) -> DMat4 {
    DMat4::from_cols_array(&m.0)
}

/// The prim's local-to-world transform at `time` (column vectors), its ancestors' composed
/// up to the root or to one that resets the stack.
fn world_transform(stage: &usd::Stage, path: &sdf::Path, time: usd::TimeCode) -> Result<DMat4> {
    let mut world = DMat4::IDENTITY;
    let mut at = Some(path.clone());
    while let Some(p) = at {
        let prim = AnyXformable(stage.prim(p.clone()));
        world = column(prim.local_to_parent_transform(time)?) * world;
        at = if prim.resets_xform_stack()? {
            None
        } else {
            p.parent()
        };
    }
    Ok(world)
}

/// One `field:` of the volume: its relationship name, the VDB file and the grid in it.
struct Field {
    name: String,
    prim: String,
    file: PathBuf,
    grid: String,
}

/// The volume's fields, each an `OpenVDBAsset` (its file resolved against the layer that
/// wrote it; its grid the field name, else the relationship's name).
fn fields_of(
    stage: &usd::Stage,
    volume: &vol::Volume,
    time: usd::TimeCode,
    base: &Path,
    what: &str,
) -> Result<Vec<Field>> {
    let mut fields = Vec::new();
    for (name, target) in volume.field_paths()? {
        let Some(asset) = vol::OpenVDBAsset::get(stage, target.clone())? else {
            bail!(
                "{what}: field '{name}' points at {target}, which is not an OpenVDBAsset prim \
                 (nulltrack reads OpenVDB fields only)"
            );
        };
        // Every value at the rendered time (a time sample wins over the default, which it
        // falls back to). A path the reader did not resolve (a time sample's) is relative to
        // the stage's directory.
        let file = match asset.file_path_attr().get_at::<sdf::Value>(time)? {
            Some(sdf::Value::AssetPath(a)) => match a.resolved_path() {
                Some(r) => PathBuf::from(r),
                None => base.join(a.as_str()),
            },
            Some(sdf::Value::String(s)) => base.join(s),
            _ => PathBuf::new(),
        };
        if file.as_os_str().is_empty() || file == base {
            bail!("{what}: field '{name}' ({target}) has no filePath");
        }
        let index = asset.field_index_attr().get_at::<i32>(time)?;
        if let Some(index) = index.filter(|i| *i != 0) {
            bail!(
                "{what}: field '{name}' ({target}) asks for fieldIndex {index}; nulltrack reads \
                 a grid by its name (the first of that name: fieldIndex 0)"
            );
        }
        let grid = asset
            .field_name_attr()
            .get_at::<tf::Token>(time)?
            .map(|t| t.to_string())
            .filter(|g| !g.is_empty())
            .unwrap_or_else(|| name.clone());
        fields.push(Field {
            name,
            prim: target.to_string(),
            file,
            grid,
        });
    }
    Ok(fields)
}

/// USD's camera defaults (UsdGeomCamera's fallbacks), in millimetres.
const FOCAL_LENGTH: f32 = 50.0;
const HORIZONTAL_APERTURE: f32 = 20.955;
const VERTICAL_APERTURE: f32 = 15.2908;

/// A float attribute's value at `time`, or USD's fallback.
fn float_or(attr: usd::Attribute, time: usd::TimeCode, fallback: f32) -> Result<f32> {
    Ok(match attr.get_at::<sdf::Value>(time)? {
        Some(sdf::Value::Float(v)) => v,
        Some(sdf::Value::Double(v)) => v as f32,
        _ => fallback,
    })
}

/// What a stage holds for nulltrack: its first volume's fields, placement and up axis, and
/// its first camera (read by [`read_stage`] alone: the scene is built from it).
struct Mapped {
    volume: String,
    volumes: usize,
    fields: Vec<Field>,
    /// The field read as the density.
    density: usize,
    up: Up,
    placement: glam::Mat4,
    camera: Option<StageCamera>,
    cameras: usize,
}

/// A perspective camera: its prim, focal length and apertures (mm), local-to-world.
struct StageCamera {
    prim: String,
    focal: f32,
    apertures: [f32; 2],
    to_world: glam::Mat4,
}

/// Reads the stage at `path` as a render would, without its VDB files: what `nulltrack
/// check-usd` runs in a child process.
pub fn check(path: &Path) -> Result<()> {
    let where_ = path.display().to_string();
    guarded(&where_, || read_stage(path, &where_)).map(drop)
}

/// The scene for the stage at `path`, and a sentence saying what it mapped. The stage is
/// first read in a child process (as a VDB file is: the reader aborts on some damaged files).
pub fn scene_for_usd(path: &Path) -> Result<(SceneFile, String)> {
    let where_ = path.display().to_string();
    crate::vdb::guard::check_in_child("check-usd", path, None)?;
    let m = guarded(&where_, || read_stage(path, &where_))?;
    let density = &m.fields[m.density];
    let what = format!(
        "{where_}: volume {}, field '{}' ({})",
        m.volume, density.name, density.prim
    );
    let (mut scene, chose) =
        scene_for_vdb_placed(&density.file, Some(&density.grid), Some(m.up), m.placement)
            .with_context(|| what.clone())?;
    let mapped: Vec<String> = m
        .fields
        .iter()
        .map(|f| format!("{} -> grid '{}'", f.name, f.grid))
        .collect();
    let mut said = format!(
        "USD volume {} (fields {}; the density from '{}', the file's other grids by their \
         names as for a bare .vdb, of {}), placed by its transform, {} up",
        m.volume,
        mapped.join(", "),
        density.name,
        density.file.display(),
        if m.up == Up::Z { "z" } else { "y" }
    );
    match &m.camera {
        Some(c) => {
            let [h_ap, v_ap] = c.apertures;
            let eye = c.to_world.transform_point3(Vec3::ZERO);
            let forward = c.to_world.transform_vector3(-Vec3::Z).normalize();
            let cam = &mut scene.camera;
            cam.eye = eye.to_array();
            cam.target = (eye + forward).to_array();
            cam.up = c.to_world.transform_vector3(Vec3::Y).normalize().to_array();
            cam.fov = (2.0 * (0.5 * v_ap / c.focal).atan()).to_degrees();
            // The image shows the whole aperture: its aspect at the default width.
            let [w, _] = cam.resolution;
            cam.resolution = [w, ((w as f32 * v_ap / h_ap).round() as u32).max(1)];
            said += &format!(
                ", seen by camera {} (focal length {} mm, aperture {h_ap} x {v_ap} mm)",
                c.prim, c.focal
            );
            if m.cameras > 1 {
                said += &format!(", the first of its {} cameras", m.cameras);
            }
        }
        None => said += ", framed (the stage has no camera)",
    }
    if m.volumes > 1 {
        said += &format!("; the first of its {} volumes", m.volumes);
    }
    Ok((scene, format!("{said}; {chose}")))
}

/// Runs `read` (which reads a stage with the openusd crate), its errors naming the file, a
/// panic of the reader (on a damaged file it does not check) becoming such an error, without
/// the panic's message on stderr.
fn guarded<T>(where_: &str, read: impl FnOnce() -> Result<T>) -> Result<T> {
    use std::cell::Cell;
    thread_local!(static READING: Cell<bool> = const { Cell::new(false) });
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !READING.get() {
                previous(info)
            }
        }));
    });
    READING.set(true);
    let read = std::panic::catch_unwind(std::panic::AssertUnwindSafe(read));
    READING.set(false);
    // The reader's own errors do not name the file.
    let named = |e: anyhow::Error| match format!("{e:#}").contains(where_) {
        true => e,
        false => e.context(where_.to_string()),
    };
    read.map(|r| r.map_err(named)).unwrap_or_else(|payload| {
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        bail!("{where_}: the file is damaged: the USD reader failed on it ({message})")
    })
}

fn read_stage(path: &Path, where_: &str) -> Result<Mapped> {
    let text = path
        .to_str()
        .with_context(|| format!("{where_}: path is not valid UTF-8"))?;
    if !path.is_file() {
        bail!("cannot read the USD stage {where_}: no such file");
    }
    let stage = usd::Stage::open(text)
        .map_err(|e| anyhow::anyhow!("{where_}: not a USD stage nulltrack can read: {e:#}"))?;
    let (mut volumes, mut cameras) = (Vec::new(), Vec::new());
    let mut failed = None;
    stage.traverse(usd::PrimPredicate::DEFAULT, |p| {
        match stage.prim(p.clone()).type_name() {
            Ok(t) => match t.as_deref() {
                Some("Volume") => volumes.push(p.clone()),
                Some("Camera") => cameras.push(p.clone()),
                _ => {}
            },
            Err(e) => {
                failed.get_or_insert(e);
            }
        }
    })?;
    if let Some(e) = failed {
        bail!("{where_}: {e:#}");
    }
    let Some(volume_path) = volumes.first() else {
        bail!(
            "{where_}: the stage has no volume to render (no UsdVolVolume prim, `def Volume`, \
             with OpenVDBAsset fields)"
        );
    };
    let what = format!("{where_}: volume {volume_path}");
    let time = usd::TimeCode::new(stage.start_time_code());
    let volume = vol::Volume::get(&stage, volume_path.clone())?
        .with_context(|| format!("{what}: not a Volume"))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let fields = fields_of(&stage, &volume, time, base, &what)?;
    let density = fields
        .iter()
        .position(|f| f.name == "density")
        .or_else(|| fields.iter().position(|f| f.grid == "density"))
        .or((!fields.is_empty()).then_some(0))
        .with_context(|| format!("{what} has no field: relationships to OpenVDBAsset prims"))?;
    if let Some(other) = fields.iter().find(|f| f.file != fields[density].file) {
        let d = &fields[density];
        bail!(
            "{what}: its fields read two files ('{}' {}, '{}' {}); nulltrack renders the \
             grids of one file",
            d.name,
            d.file.display(),
            other.name,
            other.file.display()
        );
    }
    let up = match stage.stage_metadata("upAxis")? {
        Some(sdf::Value::Token(t)) if t.as_str() == "Z" => Up::Z,
        Some(sdf::Value::Token(t)) if t.as_str() != "Y" => {
            bail!("{where_}: upAxis '{t}': expected Y or Z")
        }
        _ => Up::Y,
    };
    let placement = world_transform(&stage, volume_path, time)?;
    if placement.row(3) != glam::DVec4::W {
        bail!(
            "{what}: its transform is projective (last row {:?}), not affine",
            placement.row(3)
        );
    }
    let placement = placement.as_mat4();
    let camera = match cameras.first() {
        Some(c) => Some(camera_of(&stage, c, time, where_)?),
        None => None,
    };
    Ok(Mapped {
        volume: volume_path.to_string(),
        volumes: volumes.len(),
        fields,
        density,
        up,
        placement,
        camera,
        cameras: cameras.len(),
    })
}

fn camera_of(
    stage: &usd::Stage,
    c: &sdf::Path,
    time: usd::TimeCode,
    where_: &str,
) -> Result<StageCamera> {
    let camera = geom::Camera::get(stage, c.clone())?
        .with_context(|| format!("{where_}: {c} is not a Camera"))?;
    if let Some(sdf::Value::Token(p)) = camera.projection_attr().get_at::<sdf::Value>(time)?
        && p.as_str() != "perspective"
    {
        bail!(
            "{where_}: camera {c} has a {p} projection; nulltrack's camera is a pinhole \
             (perspective)"
        );
    }
    let focal = float_or(camera.focal_length_attr(), time, FOCAL_LENGTH)?;
    let h_ap = float_or(camera.horizontal_aperture_attr(), time, HORIZONTAL_APERTURE)?;
    let v_ap = float_or(camera.vertical_aperture_attr(), time, VERTICAL_APERTURE)?;
    let sane = |v: f32| v.is_finite() && v > 0.0 && v < 1e6;
    if !(sane(focal) && sane(h_ap) && sane(v_ap)) {
        bail!(
            "{where_}: camera {c}: focal length {focal} mm and aperture {h_ap} x {v_ap} mm: \
             expected positive values"
        );
    }
    let to_world = world_transform(stage, c, time)?.as_mat4();
    if !to_world.is_finite() {
        bail!("{where_}: camera {c}: its transform is not finite");
    }
    Ok(StageCamera {
        prim: c.to_string(),
        focal,
        apertures: [h_ap, v_ap],
        to_world,
    })
}
