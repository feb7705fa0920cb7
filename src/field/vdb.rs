//! The `vdb` node: a scalar grid of a VDB file, placed in the scene, sampled trilinearly.
//!
//! ```toml
//! [density.nodes.smoke]
//! kind = "vdb"
//! file = "assets/smoke_plume_res64_f60_full.vdb"   # relative to the scene file
//! grid = "density"
//! ```
//! Its keys are [`VdbSpec`]'s.
//!
//! A channel of a staggered grid (its class `staggered`: Blender's `velocity`, each component
//! stored on the face below its voxel, OpenVDB's MAC layout) is read at its faces' positions,
//! half a voxel below the voxel centre along its own axis; other vec3 grids (Houdini's `vel`)
//! are cell-centred.
//!
//! Range: the tree's own minimum and maximum over the voxels whose trilinear stencil reaches
//! the box (the bridge visits only the tree nodes that overlap it).

use super::warp::{ScaleSpec, check_placement, placement};
use super::{Field, FieldEval, Node, finite};
use crate::bbox::{Aabb, Interval};
use crate::vdb::{Precision, ScalarGrid, VdbFile};
use anyhow::{Context, Result};
use glam::{Affine3A, Vec3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

defaults! {
    VALUE_SCALE: f32 = 1.0;
}
const GRID: &str = "density";

/// `kind = "vdb"`: a scalar grid of a VDB file (or a channel of a vec3 grid), placed in the
/// scene, sampled trilinearly.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VdbSpec {
    /// The `.vdb` file, relative to the scene file; `####` (or `%04d`) in its name is the
    /// frame number of a sequence (`--frames`).
    pub file: PathBuf,
    /// The grid's name in the file.
    #[serde(default = "grid")]
    pub grid: String,
    /// A channel of a vec3 grid (a colour, a velocity). Default: none, a float or double
    /// grid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub component: Option<Channel>,
    /// The grid's translation in the scene, in world units (after `rotate` and `scale`).
    #[serde(default)]
    pub translate: [f32; 3],
    /// The grid's rotation, in degrees about x, then y, then z.
    #[serde(default)]
    pub rotate: [f32; 3],
    /// The grid's scale: a number or per axis `[x, y, z]`.
    #[serde(default)]
    pub scale: ScaleSpec,
    /// Multiplies the values read.
    #[serde(default = "default::VALUE_SCALE")]
    pub value_scale: f32,
    /// Added to the values read, after `value_scale`.
    #[serde(default)]
    pub value_offset: f32,
}

fn grid() -> String {
    GRID.into()
}

/// A channel of a vec3 grid: `r`, `g`, `b` or, the same channels, `x`, `y`, `z`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Channel {
    R,
    G,
    B,
    X,
    Y,
    Z,
}

impl Channel {
    fn index(self) -> u8 {
        match self {
            Channel::R | Channel::X => 0,
            Channel::G | Channel::Y => 1,
            Channel::B | Channel::Z => 2,
        }
    }
}

impl VdbSpec {
    pub fn validate(&self, node: &str) -> Result<()> {
        check_placement(node, self.translate, self.rotate, self.scale)?;
        finite(node, "value_scale", &[self.value_scale])?;
        finite(node, "value_offset", &[self.value_offset])
    }

    /// Opens the file (once per path, through `loader`) and the grid.
    pub(super) fn node(&self, name: &str, loader: &mut Loader) -> Result<VdbNode> {
        let mut to_scene = placement(self.translate, self.rotate, self.scale);
        let vdb = loader
            .file(&self.file, &self.grid)
            .with_context(|| format!("density node '{name}', key 'file'"))?;
        let scalar = match self.component {
            None => vdb.scalar_grid(&self.grid),
            Some(c) => vdb.component_grid(&self.grid, c.index()),
        }
        .with_context(|| format!("density node '{name}', key 'grid'"))?;
        let info = vdb.grid_info(&self.grid)?;
        if let Some(c) = self.component
            && info.grid_class == "staggered"
        {
            // A staggered (MAC) grid holds component c of voxel i at the face below it, at
            // index i - 1/2 along axis c: the tree's position of a point is half an index step
            // above it along c.
            let step = info.index_to_world().col(c.index() as usize).truncate();
            to_scene *= Affine3A::from_translation(-0.5 * step.as_vec3());
        }
        let v = Vec3::new(
            info.voxel_size.x as f32,
            info.voxel_size.y as f32,
            info.voxel_size.z as f32,
        );
        // The finest voxel edge in scene units (the placement's largest stretch).
        let stretch = to_scene
            .matrix3
            .to_cols_array()
            .iter()
            .fold(0.0f32, |a, m| a.max(m.abs()));
        let (lo, hi) = info.world_bounds();
        let slot = loader.add_grid(scalar, v.min_element() * stretch);
        let lattice = Lattice::of(&info.index_to_world, &to_scene);
        let identity = to_scene.abs_diff_eq(Affine3A::IDENTITY, 0.0);
        Ok(VdbNode {
            slot,
            to_grid: (!identity).then(|| to_scene.inverse()),
            // A trilinear lookup reaches half a voxel beyond the active box's voxel edge.
            grid_bounds: Aabb::new(lo, hi).expand(v * 0.5),
            value_scale: self.value_scale,
            value_offset: self.value_offset,
            lattice,
        })
    }
}

/// The voxel centres of a grid in the scene, `origin + i * spacing` per axis, where the
/// grid's transform and its placement are axis-aligned (no rotation or shear): the points
/// at which its trilinear field's extremes over a box can be found (with the box's faces).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lattice {
    pub origin: Vec3,
    pub spacing: Vec3,
}

impl Lattice {
    /// From OpenVDB's index-to-world matrix (row-major, acting on row vectors) and the
    /// node's placement; `None` if either rotates or shears.
    fn of(index_to_world: &[f64], to_scene: &Affine3A) -> Option<Lattice> {
        let m = |r: usize, c: usize| index_to_world[4 * r + c] as f32;
        let p = to_scene.matrix3;
        let off_diagonal = [
            m(0, 1),
            m(0, 2),
            m(1, 0),
            m(1, 2),
            m(2, 0),
            m(2, 1),
            p.x_axis.y,
            p.x_axis.z,
            p.y_axis.x,
            p.y_axis.z,
            p.z_axis.x,
            p.z_axis.y,
        ];
        if index_to_world.len() != 16 || off_diagonal.iter().any(|v| *v != 0.0) {
            return None;
        }
        let scale = Vec3::new(p.x_axis.x, p.y_axis.y, p.z_axis.z);
        Some(Lattice {
            origin: to_scene.transform_point3(Vec3::new(m(3, 0), m(3, 1), m(3, 2))),
            spacing: (Vec3::new(m(0, 0), m(1, 1), m(2, 2)) * scale).abs(),
        })
    }

    /// Along axis `a`, the interval `[lo, hi]`'s ends and the lattice planes between them.
    pub fn planes(&self, a: usize, lo: f32, hi: f32) -> Vec<f32> {
        let (o, h) = (self.origin[a], self.spacing[a]);
        let first = ((lo - o) / h).floor() as i64 + 1;
        let last = ((hi - o) / h).ceil() as i64 - 1;
        std::iter::once(lo)
            .chain(
                (first..=last)
                    .map(|i| o + i as f32 * h)
                    .filter(|x| *x > lo && *x < hi),
            )
            .chain(std::iter::once(hi))
            .collect()
    }

    /// The tensor grid of the box's faces and the lattice planes inside it.
    pub fn points(&self, b: &Aabb) -> Vec<Vec3> {
        let (px, py, pz) = (
            self.planes(0, b.min.x, b.max.x),
            self.planes(1, b.min.y, b.max.y),
            self.planes(2, b.min.z, b.max.z),
        );
        let mut points = Vec::with_capacity(px.len() * py.len() * pz.len());
        for &x in &px {
            for &y in &py {
                for &z in &pz {
                    points.push(Vec3::new(x, y, z));
                }
            }
        }
        points
    }

    /// How many points `points` gives for a box of size `size` (at most).
    pub fn points_per_box(&self, size: Vec3) -> usize {
        let n = (size / self.spacing).ceil() + 2.0;
        (n.x * n.y * n.z) as usize
    }
}

/// What compiling loads: files (reading only the grids the graph's nodes name, once per
/// precision their float grids are held at) and the grids the nodes sample.
pub(super) struct Loader<'b> {
    base: &'b Path,
    /// Per file (relative to `base`) and grid, the precision its nodes ask for.
    held: HashMap<(PathBuf, String), Precision>,
    files: HashMap<(PathBuf, Precision), VdbFile>,
    grids: Vec<ScalarGrid>,
    finest_voxel: Option<f32>,
}

impl<'b> Loader<'b> {
    /// For `nodes`, each with whether it feeds the density alone, in a render of `spp`
    /// samples per pixel at `precision` ([`Precision::resolve`]).
    pub fn new(
        base: &'b Path,
        precision: Precision,
        spp: u32,
        nodes: impl Iterator<Item = (&'b VdbSpec, bool)>,
    ) -> Loader<'b> {
        let mut held: HashMap<(PathBuf, String), Precision> = HashMap::new();
        for (n, density_only) in nodes {
            let p = precision.resolve(spp, density_only);
            // One precision a scene: nodes of one grid differ only in whether auto may
            // reach fp8, and the grid is held at the finer.
            held.entry((base.join(&n.file), n.grid.clone()))
                .and_modify(|q| {
                    if *q != p {
                        *q = Precision::AutoHalf
                    }
                })
                .or_insert(p);
        }
        Loader {
            base,
            held,
            files: HashMap::new(),
            grids: Vec::new(),
            finest_voxel: None,
        }
    }

    /// The grids added, and the finest voxel edge among them.
    pub fn finish(self) -> (Vec<ScalarGrid>, Option<f32>) {
        (self.grids, self.finest_voxel)
    }

    /// The file at `path` (relative to the scene's directory) that holds `grid`, opened on
    /// first use with the grids the graph names in it at the same precision.
    pub fn file(&mut self, path: &Path, grid: &str) -> Result<&VdbFile> {
        let path = self.base.join(path);
        let held = self.held.get(&(path.clone(), grid.to_string()));
        let key = (path, held.copied().unwrap_or(Precision::Full));
        if !self.files.contains_key(&key) {
            let mut grids: Vec<String> = (self.held.iter())
                .filter(|((f, _), p)| *f == key.0 && **p == key.1)
                .map(|((_, g), _)| g.clone())
                .collect();
            grids.sort();
            let opened = VdbFile::open_grids(&key.0, &grids, key.1)?;
            self.files.insert(key.clone(), opened);
        }
        Ok(&self.files[&key])
    }

    /// Adds a grid whose finest voxel edge in scene units is `voxel`; returns its slot.
    pub fn add_grid(&mut self, grid: ScalarGrid, voxel: f32) -> usize {
        self.finest_voxel = Some(self.finest_voxel.map_or(voxel, |f| f.min(voxel)));
        self.grids.push(grid);
        self.grids.len() - 1
    }
}

#[derive(Clone, Debug)]
pub struct VdbNode {
    slot: usize,
    to_grid: Option<Affine3A>,
    grid_bounds: Aabb,
    value_scale: f32,
    value_offset: f32,
    pub(super) lattice: Option<Lattice>,
}

impl Node for VdbNode {
    fn support(&self, _: &Field) -> Aabb {
        let b = self.to_grid.map_or(self.grid_bounds, |m| {
            self.grid_bounds.transformed(&m.inverse())
        });
        super::arith::keeps_zero(b, self.value_offset)
    }
    fn eval(&self, ev: &mut FieldEval, p: Vec3) -> f32 {
        let q = self.to_grid.map_or(p, |m| m.transform_point3(p));
        ev.sample(self.slot, q) * self.value_scale + self.value_offset
    }
    fn range(&self, f: &Field, b: &Aabb) -> Result<Interval> {
        let g = self.to_grid.map_or(*b, |m| b.transformed(&m));
        let (lo, hi) = f.grid(self.slot).range_over_box(g.min, g.max)?;
        if lo > hi {
            // Nothing finite there (a NaN tile): lookups read NaN, which the medium reads as
            // 0 — not an unbounded range.
            return Ok(Interval::point(0.0));
        }
        Ok(Interval::new(lo, hi).map_monotonic(|v| self.value_scale * v + self.value_offset))
    }
}
