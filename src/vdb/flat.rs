//! A read-only, flat copy of a loaded grid's tree, built once when the grid is opened, so
//! that a trilinear lookup runs in Rust, inlined into tracking, with no call across the
//! bridge and no tree walk. NanoVDB's idea (nodes found from coordinate bits, no pointers
//! chased), with one change for trilinear lookups: each leaf is stored as a 9^3 brick, its
//! 8^3 values plus the first layer of its +x, +y and +z neighbours, so a cell's 8 corners
//! always lie in the brick of its first corner.
//!
//! Layout: OpenVDB's lower internal nodes (128^3 voxels, 16^3 leaves) by their coordinates'
//! high bits, in a sorted table; per node, 4096 brick ids (0: the background). Bricks are
//! made for leaves, for leaf-sized tiles, and for the background leaves just below (in x, y
//! or z) either, where a cell can straddle into them. A 128^3 tile is a node entry of its own
//! and a root tile (4096^3) a box searched only where no node is; a cell that straddles out
//! of those (or out of the background) reads its 8 corners one by one.

use super::ffi::bridge;
use glam::{DVec3, IVec3, Vec3};
use std::collections::HashMap;
use std::sync::Arc;

/// log2 of a lower internal node's edge in voxels.
const NODE_LOG2: i32 = 7;
/// A brick: a leaf's 8^3 values and one layer of its neighbours, x slowest, z fastest.
const BRICK: usize = 9 * 9 * 9;

#[inline]
fn brick_offset(x: usize, y: usize, z: usize) -> usize {
    (x * 9 + y) * 9 + z
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Entry {
    /// A node's block of brick ids in `slots`.
    Node(u32),
    /// A 128^3 tile of one value.
    Tile(f32),
}

/// What covers a leaf-sized region: a brick, or one value (a tile or the background).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Region {
    Brick(u32),
    Constant(f32),
}

enum ToIndex {
    Affine([f64; 12]),
    /// A map that is not affine (a frustum): OpenVDB's own, through the bridge.
    Map,
}

pub(super) struct FlatTree {
    to_index: ToIndex,
    background: f32,
    /// (node coordinates >> 7, entry), sorted.
    nodes: Vec<([i32; 3], Entry)>,
    /// Per node, 4096 brick ids (x, y, z leaf bits, z fastest); 0: the background.
    slots: Vec<u32>,
    /// BRICK values per brick id (brick 0 is unused).
    bricks: Vec<f32>,
    /// Root tiles: (first voxel, edge, value).
    root_tiles: Vec<(IVec3, i32, f32)>,
    /// Answers `ToIndex::Map`.
    grid: Arc<cxx::UniquePtr<bridge::ScalarGrid>>,
}

impl FlatTree {
    pub fn new(grid: Arc<cxx::UniquePtr<bridge::ScalarGrid>>) -> FlatTree {
        let inv = grid.inventory();
        let mut tree = FlatTree {
            to_index: match inv.world_to_index.try_into() {
                Ok(m) if inv.linear => ToIndex::Affine(m),
                _ => ToIndex::Map,
            },
            background: inv.background,
            nodes: Vec::new(),
            slots: Vec::new(),
            bricks: vec![inv.background; BRICK],
            root_tiles: Vec::new(),
            grid,
        };
        let mut build = Build {
            nodes: HashMap::new(),
            origins: vec![IVec3::MAX],
        };
        for t in &inv.tiles {
            let c = IVec3::new(t.min.x, t.min.y, t.min.z);
            match t.edge {
                8 => build.brick(&mut tree, c, |b| b.fill(t.value)),
                128 => {
                    build.nodes.insert(node_key(c), Entry::Tile(t.value));
                }
                edge => tree.root_tiles.push((c, edge, t.value)),
            }
        }
        for l in &inv.leaves {
            // SAFETY: a loaded leaf's buffer holds 512 floats, alive while `grid` is; it is
            // only read here.
            let data = unsafe { std::slice::from_raw_parts(l.data as *const f32, 512) };
            let c = IVec3::new(l.origin.x, l.origin.y, l.origin.z);
            build.brick(&mut tree, c, |b| {
                for (x, row) in data.chunks_exact(64).enumerate() {
                    for (y, col) in row.chunks_exact(8).enumerate() {
                        let o = brick_offset(x, y, 0);
                        b[o..o + 8].copy_from_slice(col);
                    }
                }
            });
        }
        // Background leaves below a brick (in x, y or z), where cells straddle into it.
        for i in 1..build.origins.len() {
            for n in 1..8 {
                let below = build.origins[i] - 8 * IVec3::new(n >> 2, (n >> 1) & 1, n & 1);
                build.brick(&mut tree, below, |_| {});
            }
        }
        let origins = build.origins;
        tree.nodes = build.nodes.into_iter().collect();
        tree.nodes.sort_unstable_by_key(|(k, _)| *k);
        // The bricks' neighbour layers, from the values just placed.
        for (id, c) in origins.iter().enumerate().skip(1) {
            for x in 0..9 {
                for y in 0..9 {
                    for z in 0..9 {
                        if x == 8 || y == 8 || z == 8 {
                            let v = tree.value(*c + IVec3::new(x as i32, y as i32, z as i32));
                            tree.bricks[id * BRICK + brick_offset(x, y, z)] = v;
                        }
                    }
                }
            }
        }
        tree
    }

    #[inline]
    fn to_index(&self, p: Vec3) -> DVec3 {
        let (x, y, z) = (p.x as f64, p.y as f64, p.z as f64);
        match &self.to_index {
            ToIndex::Affine(m) => DVec3::new(
                m[0] * x + m[1] * y + m[2] * z + m[3],
                m[4] * x + m[5] * y + m[6] * z + m[7],
                m[8] * x + m[9] * y + m[10] * z + m[11],
            ),
            ToIndex::Map => {
                let q = self.grid.world_to_index(bridge::Vec3d { x, y, z });
                DVec3::new(q.x, q.y, q.z)
            }
        }
    }

    /// What covers the leaf-sized region of voxel `c`.
    fn region(&self, c: IVec3) -> Region {
        let key = node_key(c);
        match self.nodes.binary_search_by_key(&key, |(k, _)| *k) {
            Ok(i) => match self.nodes[i].1 {
                Entry::Node(b) => match self.slots[slot_index(b, c)] {
                    0 => Region::Constant(self.background),
                    id => Region::Brick(id),
                },
                Entry::Tile(v) => Region::Constant(v),
            },
            Err(_) => Region::Constant(self.root_tile(c).unwrap_or(self.background)),
        }
    }

    /// The value of the root tile holding voxel `c`, if one does.
    fn root_tile(&self, c: IVec3) -> Option<f32> {
        self.root_tiles
            .iter()
            .find(|(min, edge, _)| {
                let d = c - *min;
                d.cmpge(IVec3::ZERO).all() && d.cmplt(IVec3::splat(*edge)).all()
            })
            .map(|t| t.2)
    }

    /// The value of voxel `c`.
    fn value(&self, c: IVec3) -> f32 {
        match self.region(c) {
            Region::Brick(id) => {
                let l = |v: i32| (v & 7) as usize;
                self.bricks[id as usize * BRICK + brick_offset(l(c.x), l(c.y), l(c.z))]
            }
            Region::Constant(v) => v,
        }
    }
}

/// The nodes by key while building, and the first voxel of each brick.
struct Build {
    nodes: HashMap<[i32; 3], Entry>,
    origins: Vec<IVec3>,
}

impl Build {
    /// A brick for the leaf-sized region at `c` (its interior set by `fill`, else the
    /// background), unless one is there, or the region lies in a tile (128^3 or root).
    fn brick(&mut self, tree: &mut FlatTree, c: IVec3, fill: impl FnOnce(&mut [f32])) {
        let key = node_key(c);
        if !self.nodes.contains_key(&key) && tree.root_tile(c).is_some() {
            return;
        }
        let entry = *self.nodes.entry(key).or_insert_with(|| {
            tree.slots.resize(tree.slots.len() + 4096, 0);
            Entry::Node((tree.slots.len() / 4096 - 1) as u32)
        });
        let Entry::Node(b) = entry else { return };
        let slot = &mut tree.slots[slot_index(b, c)];
        if *slot != 0 {
            return;
        }
        *slot = self.origins.len() as u32;
        self.origins.push(c);
        let start = tree.bricks.len();
        tree.bricks.resize(start + BRICK, tree.background);
        fill(&mut tree.bricks[start..]);
    }
}

#[inline]
fn node_key(c: IVec3) -> [i32; 3] {
    [c.x >> NODE_LOG2, c.y >> NODE_LOG2, c.z >> NODE_LOG2]
}

#[inline]
fn slot_index(block: u32, c: IVec3) -> usize {
    let l = |v: i32| ((v >> 3) & 15) as usize;
    ((block as usize) << 12) | (l(c.x) << 8) | (l(c.y) << 4) | l(c.z)
}

/// One thread's trilinear sampler (world space) over a grid's [`FlatTree`]: it keeps the
/// region of the last cell's first corner, so lookups along a ray rarely search.
pub struct Sampler {
    tree: Arc<FlatTree>,
    /// The leaf-sized region (voxel coordinates >> 3) last looked up, and what covers it.
    key: IVec3,
    region: Region,
}

impl Sampler {
    pub(super) fn new(tree: Arc<FlatTree>) -> Sampler {
        Sampler {
            tree,
            key: IVec3::MAX,
            region: Region::Constant(0.0),
        }
    }

    /// The value of the trilinear field at `p` (world space); non-finite or out-of-range
    /// points read the background.
    #[inline]
    pub fn sample(&mut self, p: Vec3) -> f32 {
        let q = self.tree.to_index(p);
        const LIMIT: f64 = 1.0e9;
        if !(q.x.abs() < LIMIT && q.y.abs() < LIMIT && q.z.abs() < LIMIT) {
            return self.tree.background;
        }
        // floor by truncation: baseline x86-64 has no floor instruction, f64::floor is a call.
        let ifloor = |a: f64| {
            let t = a as i32;
            t - (a < t as f64) as i32
        };
        let c = IVec3::new(ifloor(q.x), ifloor(q.y), ifloor(q.z));
        let (tx, ty, tz) = (
            (q.x - c.x as f64) as f32,
            (q.y - c.y as f64) as f32,
            (q.z - c.z as f64) as f32,
        );
        let v = self.corners(c);
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let c00 = lerp(v[0], v[1], tz);
        let c01 = lerp(v[2], v[3], tz);
        let c10 = lerp(v[4], v[5], tz);
        let c11 = lerp(v[6], v[7], tz);
        lerp(lerp(c00, c01, ty), lerp(c10, c11, ty), tx)
    }

    /// The 8 corner values of the cell whose first corner is voxel `c`, ordered by
    /// (dx << 2) | (dy << 1) | dz.
    #[inline]
    fn corners(&mut self, c: IVec3) -> [f32; 8] {
        let key = c >> 3;
        if key != self.key {
            self.key = key;
            self.region = self.tree.region(c);
        }
        let l = |v: i32| (v & 7) as usize;
        match self.region {
            Region::Brick(id) => {
                let start = id as usize * BRICK + brick_offset(l(c.x), l(c.y), l(c.z));
                let b = &self.tree.bricks[start..start + 92];
                [b[0], b[1], b[9], b[10], b[81], b[82], b[90], b[91]]
            }
            Region::Constant(v) if l(c.x) != 7 && l(c.y) != 7 && l(c.z) != 7 => [v; 8],
            // Straddling out of a tile or the background: corner by corner.
            Region::Constant(_) => std::array::from_fn(|n| {
                let n = n as i32;
                self.tree.value(c + IVec3::new(n >> 2, (n >> 1) & 1, n & 1))
            }),
        }
    }
}
