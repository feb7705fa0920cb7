//! A read-only, flat index over a loaded grid's tree, built once when the grid is opened, so
//! that a trilinear lookup runs in Rust, inlined into tracking, with no call across the
//! bridge and no tree walk: NanoVDB's idea (nodes found from coordinate bits, no pointers
//! chased) over OpenVDB's own leaf buffers, which it points at rather than copies. (Measured:
//! leaves copied as 9^3 bricks padded with their neighbours, which spare a lookup its
//! leaf-border cases, were no faster in renders, 0.97-1.00x, and doubled the peak memory of
//! a 55M-voxel asset: a render's lookups wait on the cache, not on the arithmetic.)
//!
//! Layout: OpenVDB's lower internal nodes (128^3 voxels, 16^3 leaves) by their coordinates'
//! high bits, in a sorted table; per node, 4096 leaf ids; per id, 512 values. Tiles become
//! constant leaves (one per distinct value); a 128^3 tile is a node entry of its own, a root
//! tile (4096^3) a box searched only where no node is. The values are floats, halves (IEEE
//! binary16, widened on each read) or Fp8 leaves (an offset and a scale, then a byte a
//! value), as the grid holds them (`super::Precision`).

use super::Precision;
use super::ffi::bridge;
use glam::{DVec3, IVec3, Vec3};
use std::collections::HashMap;
use std::sync::Arc;

/// log2 of a lower internal node's edge in voxels.
const NODE_LOG2: i32 = 7;
const LEAF_VALUES: usize = 512;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Entry {
    /// A node's block of leaf ids in `slots`.
    Node(u32),
    /// A 128^3 tile: one constant leaf.
    Tile(u32),
}

enum ToIndex {
    /// An axis-aligned map (a scale and a translation per axis: every grid Houdini, Blender
    /// and OpenVDB's tools write), the same values as `Affine` with its zeros, in 3 of its 9
    /// products.
    Scale(DVec3, DVec3),
    Affine([f64; 12]),
    /// A map that is not affine (a frustum): OpenVDB's own, through the bridge.
    Map,
}

impl ToIndex {
    /// A row-major 3x4 world-to-index matrix, as `Scale` where it has no off-diagonal terms.
    fn from_affine(m: [f64; 12]) -> ToIndex {
        if [m[1], m[2], m[4], m[6], m[8], m[9]] == [0.0; 6] {
            ToIndex::Scale(DVec3::new(m[0], m[5], m[10]), DVec3::new(m[3], m[7], m[11]))
        } else {
            ToIndex::Affine(m)
        }
    }
}

pub(super) struct FlatTree {
    to_index: ToIndex,
    background: f32,
    /// (node coordinates >> 7, entry), sorted.
    nodes: Vec<([i32; 3], Entry)>,
    /// Per node, 4096 leaf ids (x, y, z leaf bits, z fastest); id 0 is the background.
    slots: Vec<u32>,
    /// How the leaves hold their values.
    held: Precision,
    /// Per leaf id, the address of its 512 values (z fastest): the grid's, or `constants`;
    /// only the constants' where the grid's leaves are `strided`.
    leaves: Vec<*const u8>,
    /// Where the grid's leaves lie one after another, equally spaced (as the bridge's store
    /// holds them; its leaf `k` is the id `first + k`): (first, leaves, the address of leaf
    /// 0, bytes a leaf). A leaf's address is then computed, as an integer like the table's,
    /// rather than read from a table of megabytes: one cache miss fewer a leaf.
    strided: Option<(u32, u32, usize, usize)>,
    /// Leaves of one value each (tiles and the background), owned here, in the tree's
    /// layout: 512 floats, 512 halves in the box's first half, or an Fp8 leaf of offset `v`,
    /// scale 0 and codes 0. Boxed, since `leaves` points into them and the vector's growth
    /// must not move them.
    #[allow(clippy::vec_box)]
    constants: Vec<Box<[f32; LEAF_VALUES]>>,
    /// Root tiles: (first voxel, edge, leaf id).
    root_tiles: Vec<(IVec3, i32, u32)>,
    /// Keeps the leaf buffers alive (and answers `ToIndex::Map`).
    grid: Arc<cxx::UniquePtr<bridge::ScalarGrid>>,
}

// SAFETY: the tree is immutable once built; its pointers are into the grid it holds (a
// loaded OpenVDB tree is never modified) or into its own boxes.
unsafe impl Send for FlatTree {}
unsafe impl Sync for FlatTree {}

impl FlatTree {
    pub fn new(grid: Arc<cxx::UniquePtr<bridge::ScalarGrid>>) -> FlatTree {
        let inv = grid.inventory();
        let mut tree = FlatTree {
            to_index: match inv.world_to_index.try_into() {
                Ok(m) if inv.linear => ToIndex::from_affine(m),
                _ => ToIndex::Map,
            },
            background: inv.background,
            nodes: Vec::new(),
            slots: Vec::new(),
            held: match inv.held {
                bridge::Precision::Half => Precision::Half,
                bridge::Precision::Fp8 => Precision::Fp8,
                _ => Precision::Full,
            },
            leaves: Vec::new(),
            strided: None,
            constants: Vec::new(),
            root_tiles: Vec::new(),
            grid,
        };
        let mut build = Build::default();
        build.constant(&mut tree, inv.background, inv.background_bits);
        for t in &inv.tiles {
            let c = IVec3::new(t.min.x, t.min.y, t.min.z);
            let id = build.constant(&mut tree, t.value, t.bits);
            match t.edge {
                8 => build.put(&mut tree, c, id),
                128 => {
                    build.nodes.insert(node_key(c), Entry::Tile(id));
                }
                edge => tree.root_tiles.push((c, edge, id)),
            }
        }
        // Every constant leaf is made above (the background, the tiles): from here on the
        // ids are the grid's leaves, which `strided` relies on.
        let first = tree.leaves.len();
        for l in &inv.leaves {
            tree.leaves.push(l.data as *const u8);
            let id = tree.leaves.len() as u32 - 1;
            build.put(
                &mut tree,
                IVec3::new(l.origin.x, l.origin.y, l.origin.z),
                id,
            );
        }
        tree.nodes = build.nodes.into_iter().collect();
        tree.nodes.sort_unstable_by_key(|(k, _)| *k);
        tree.slots = in_huge_pages(&tree.slots);
        if let Some(stride) = stride_of(&tree.leaves[first..]) {
            let count = (tree.leaves.len() - first) as u32;
            tree.strided = Some((first as u32, count, tree.leaves[first] as usize, stride));
            tree.leaves.truncate(first);
        }
        tree.leaves = in_huge_pages(&tree.leaves);
        tree
    }

    #[inline]
    fn to_index(&self, p: Vec3) -> DVec3 {
        let (x, y, z) = (p.x as f64, p.y as f64, p.z as f64);
        match &self.to_index {
            ToIndex::Scale(s, t) => DVec3::new(x, y, z) * *s + *t,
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

    fn find(&self, key: [i32; 3]) -> Option<Entry> {
        self.nodes
            .binary_search_by_key(&key, |(k, _)| *k)
            .ok()
            .map(|i| self.nodes[i].1)
    }

    pub fn precision(&self) -> Precision {
        self.held
    }

    /// The values of the leaf holding voxel `c`, given its node's entry.
    fn leaf(&self, entry: Option<Entry>, c: IVec3) -> *const u8 {
        let id = match entry {
            Some(Entry::Node(b)) => self.slots[slot_index(b, c)],
            Some(Entry::Tile(id)) => id,
            None => self
                .root_tiles
                .iter()
                .find(|(min, edge, _)| {
                    let d = c - *min;
                    d.cmpge(IVec3::ZERO).all() && d.cmplt(IVec3::splat(*edge)).all()
                })
                .map_or(0, |t| t.2),
        };
        match self.strided {
            Some((first, count, base, stride)) if id >= first => {
                debug_assert!(id - first < count, "leaf id {id} past the grid's leaves");
                (base + (id - first) as usize * stride) as *const u8
            }
            _ => self.leaves[id as usize],
        }
    }
}

/// The bytes from each leaf's address to the next if they are the same for all (at least
/// two leaves, one after another upwards), else `None`.
fn stride_of(leaves: &[*const u8]) -> Option<usize> {
    let [a, b, ..] = leaves else { return None };
    let stride = (*b as usize).checked_sub(*a as usize).filter(|s| *s > 0)?;
    leaves
        .windows(2)
        .all(|w| w[1] as usize == w[0] as usize + stride)
        .then_some(stride)
}

/// What building looks things up in: leaf ids by constant value, node entries by key.
#[derive(Default)]
struct Build {
    by_value: HashMap<u32, u32>,
    nodes: HashMap<[i32; 3], Entry>,
}

impl Build {
    /// The id of a leaf holding `v` everywhere (the bits of its half `h` in a half tree),
    /// made on first use.
    fn constant(&mut self, tree: &mut FlatTree, v: f32, h: u16) -> u32 {
        *self.by_value.entry(v.to_bits()).or_insert_with(|| {
            let mut b = Box::new([v; LEAF_VALUES]);
            match tree.held {
                Precision::Half => {
                    let halves = b.as_mut_ptr() as *mut u16;
                    // SAFETY: 512 halves fill the first half of the box's 512 floats (2048
                    // bytes), whose alignment (4) exceeds a half's.
                    unsafe { std::slice::from_raw_parts_mut(halves, LEAF_VALUES).fill(h) };
                }
                Precision::Fp8 => {
                    // Offset v, scale 0, and 512 codes of 0 in the next 128 floats' bytes.
                    b.fill(0.0);
                    b[0] = v;
                }
                _ => {}
            }
            tree.leaves.push(b.as_ptr() as *const u8);
            tree.constants.push(b);
            tree.leaves.len() as u32 - 1
        })
    }

    /// Leaf `id` at the leaf holding voxel `c`, in a node block made on first use.
    fn put(&mut self, tree: &mut FlatTree, c: IVec3, id: u32) {
        let entry = *self.nodes.entry(node_key(c)).or_insert_with(|| {
            tree.slots.resize(tree.slots.len() + 4096, 0);
            Entry::Node((tree.slots.len() / 4096 - 1) as u32)
        });
        if let Entry::Node(b) = entry {
            tree.slots[slot_index(b, c)] = id;
        }
    }
}

/// A copy of `v` in memory the kernel is asked to back by pages of 2 MiB (transparent huge
/// pages), as the bridge holds leaf values: a lookup reads a slot and a leaf's address at
/// random in tables of megabytes (32 MiB of slots for the 436M-voxel cloud), where pages of
/// 4 KiB miss the TLB as well as the cache. The advice is asked before the copy writes the
/// pages, so freshly mapped ones (glibc maps large allocations afresh) are made large as
/// they are first written; reused heap, or a refusal, leaves them small.
fn in_huge_pages<T: Copy>(v: &[T]) -> Vec<T> {
    let mut out = Vec::with_capacity(v.len());
    let bytes = std::mem::size_of_val(v);
    const PAGE: usize = 4096;
    let start = (out.as_mut_ptr() as usize).next_multiple_of(PAGE);
    let end = (out.as_mut_ptr() as usize + bytes) & !(PAGE - 1);
    if end > start {
        // SAFETY: advice on whole pages inside the vector's own allocation; it changes
        // neither the memory's contents nor its ownership.
        unsafe { libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE) };
    }
    out.extend_from_slice(v);
    out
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

/// One thread's trilinear sampler (world space) over a grid's `FlatTree`: it keeps the
/// 2x2x2 block of leaves around the last cell, so lookups along a ray rarely search.
pub struct Sampler {
    tree: Arc<FlatTree>,
    /// The block's first leaf origin; `loaded` flags which of its 8 slots are found.
    block_origin: IVec3,
    loaded: u8,
    slot: [*const u8; 8],
    /// The last node searched for, and what was found.
    node: ([i32; 3], Option<Entry>),
}

// SAFETY: the pointers are into the shared, immutable tree the sampler holds an Arc of.
unsafe impl Send for Sampler {}

impl Sampler {
    pub(super) fn new(tree: Arc<FlatTree>) -> Sampler {
        Sampler {
            tree,
            block_origin: IVec3::MAX,
            loaded: 0,
            slot: [std::ptr::null(); 8],
            node: ([i32::MAX; 3], None),
        }
    }

    /// The value of the trilinear field at `p` (world space); non-finite or out-of-range
    /// points read the background.
    #[inline]
    pub fn sample(&mut self, p: Vec3) -> f32 {
        let Some((i, j, k, t)) = self.cell(p) else {
            return self.tree.background;
        };
        let v = self.corners(i, j, k);
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let c00 = lerp(v[0], v[1], t.z);
        let c01 = lerp(v[2], v[3], t.z);
        let c10 = lerp(v[4], v[5], t.z);
        let c11 = lerp(v[6], v[7], t.z);
        lerp(lerp(c00, c01, t.y), lerp(c10, c11, t.y), t.x)
    }

    /// One of the 8 voxels the trilinear lookup at `p` weighs, picked with its weight by `u`
    /// (uniform in [0, 1)^3): per axis the upper voxel where `u < t`. Its expectation over
    /// `u` is [`Sampler::sample`]; a function of it averages that function over the voxels
    /// (stochastic filtering: Pharr et al. 2023, as Cycles 5 reads volume grids).
    #[inline]
    pub fn sample_one_tap(&mut self, p: Vec3, u: Vec3) -> f32 {
        let Some((i, j, k, t)) = self.cell(p) else {
            return self.tree.background;
        };
        let pick = u.cmplt(t);
        let (i, j, k) = (i + pick.x as i32, j + pick.y as i32, k + pick.z as i32);
        match self.tree.held {
            Precision::Half => self.voxel::<Half>(i, j, k),
            Precision::Fp8 => self.voxel::<Fp8>(i, j, k),
            _ => self.voxel::<Full>(i, j, k),
        }
    }

    /// Makes the block of leaves whose first holds voxel (i, j, k) the current one (its
    /// slots found again as they are read).
    #[inline]
    fn enter_block(&mut self, i: i32, j: i32, k: i32) {
        let origin = IVec3::new(i & !7, j & !7, k & !7);
        if origin != self.block_origin {
            self.block_origin = origin;
            self.loaded = 0;
        }
    }

    /// The value of voxel (i, j, k), its leaf kept as the block's first.
    #[inline]
    fn voxel<T: Held>(&mut self, i: i32, j: i32, k: i32) -> f32 {
        self.enter_block(i, j, k);
        let o = (((i & 7) << 6) | ((j & 7) << 3) | (k & 7)) as usize;
        // SAFETY: a leaf has 512 values and o is below 512.
        unsafe { T::at(self.leaf(0), o) }
    }

    /// The cell of index space holding `p` (its lower corner) and the position within it, or
    /// `None` for non-finite or out-of-range points.
    #[inline]
    fn cell(&self, p: Vec3) -> Option<(i32, i32, i32, Vec3)> {
        let q = self.tree.to_index(p);
        const LIMIT: f64 = 1.0e9;
        if !(q.x.abs() < LIMIT && q.y.abs() < LIMIT && q.z.abs() < LIMIT) {
            return None;
        }
        // One rounding instruction a coordinate in the x86-64-v2 build (`.cargo/config.toml`):
        // a few percent of a render against floor by truncation and a compare.
        let f = q.floor();
        let c = f.as_ivec3();
        Some((c.x, c.y, c.z, (q - f).as_vec3()))
    }

    /// The leaf in slot `sel` ((dx << 2) | (dy << 1) | dz) of the current block.
    #[inline]
    fn leaf(&mut self, sel: usize) -> *const u8 {
        if self.loaded & (1 << sel) == 0 {
            self.loaded |= 1 << sel;
            let c = self.block_origin
                + 8 * IVec3::new((sel >> 2) as i32, ((sel >> 1) & 1) as i32, (sel & 1) as i32);
            let key = node_key(c);
            if self.node.0 != key {
                self.node = (key, self.tree.find(key));
            }
            self.slot[sel] = self.tree.leaf(self.node.1, c);
        }
        self.slot[sel]
    }

    /// The 8 corner values of the cell at (i, j, k), ordered by (dx << 2) | (dy << 1) | dz.
    #[inline]
    fn corners(&mut self, i: i32, j: i32, k: i32) -> [f32; 8] {
        match self.tree.held {
            Precision::Half => self.corners_of::<Half>(i, j, k),
            Precision::Fp8 => self.corners_of::<Fp8>(i, j, k),
            _ => self.corners_of::<Full>(i, j, k),
        }
    }

    #[inline]
    fn corners_of<T: Held>(&mut self, i: i32, j: i32, k: i32) -> [f32; 8] {
        self.enter_block(i, j, k);
        let (li, lj, lk) = ((i & 7) as usize, (j & 7) as usize, (k & 7) as usize);
        // SAFETY (both reads): a leaf has 512 values and every offset is below 512.
        if li != 7 && lj != 7 && lk != 7 {
            // The common case: all 8 corners in the first leaf.
            let d = self.leaf(0);
            let base = (li << 6) | (lj << 3) | lk;
            let at = |o: usize| unsafe { T::at(d, base + o) };
            return [at(0), at(1), at(8), at(9), at(64), at(65), at(72), at(73)];
        }
        // Straddling a leaf boundary: per axis, the second corner's leaf slot and offset.
        let sx = [0, usize::from(li == 7) << 2];
        let sy = [0, usize::from(lj == 7) << 1];
        let sz = [0, usize::from(lk == 7)];
        let ox = [li << 6, ((li + 1) & 7) << 6];
        let oy = [lj << 3, ((lj + 1) & 7) << 3];
        let oz = [lk, (lk + 1) & 7];
        std::array::from_fn(|n| {
            let (dx, dy, dz) = (n >> 2, (n >> 1) & 1, n & 1);
            let d = self.leaf(sx[dx] | sy[dy] | sz[dz]);
            unsafe { T::at(d, ox[dx] | oy[dy] | oz[dz]) }
        })
    }
}

/// How a leaf holds its values.
trait Held {
    /// Value `o` (below 512) of the leaf at `leaf`, as a float.
    ///
    /// # Safety
    /// `leaf` is a leaf of this layout.
    unsafe fn at(leaf: *const u8, o: usize) -> f32;
}

/// 512 floats.
struct Full;
/// 512 halves.
struct Half;
/// An offset and a scale (floats), then 512 codes of a byte: offset + scale * code, in
/// this order of operations (the bridge's range of the leaf computes them so).
struct Fp8;

impl Held for Full {
    #[inline]
    unsafe fn at(leaf: *const u8, o: usize) -> f32 {
        unsafe { *(leaf as *const f32).add(o) }
    }
}

impl Held for Half {
    #[inline]
    unsafe fn at(leaf: *const u8, o: usize) -> f32 {
        half_to_f32(unsafe { *(leaf as *const u16).add(o) })
    }
}

impl Held for Fp8 {
    #[inline]
    unsafe fn at(leaf: *const u8, o: usize) -> f32 {
        let h = leaf as *const f32;
        unsafe { *h + *h.add(1) * *leaf.add(8 + o) as f32 }
    }
}

/// An IEEE binary16 value (its bits) as a float, exactly, without branches: the exponent
/// and mantissa moved into a float's place and rebiased (15 to 127); a half subnormal
/// (exponent 0) by subtracting the float that the same bits would be with exponent 1, whose
/// difference is exact; exponent 31 (infinity, NaN) to the float's 255.
#[inline]
pub fn half_to_f32(h: u16) -> f32 {
    let h = h as u32;
    let sign = (h & 0x8000) << 16;
    let moved = (h & 0x7fff) << 13;
    let exponent = moved & 0x0f80_0000;
    let normal = moved + ((127 - 15) << 23);
    let special = normal + ((128 - 16) << 23);
    let subnormal = (f32::from_bits(normal + (1 << 23)) - f32::from_bits(113 << 23)).to_bits();
    let bits = if exponent == 0x0f80_0000 {
        special
    } else if exponent == 0 {
        subnormal
    } else {
        normal
    };
    f32::from_bits(bits | sign)
}

#[cfg(test)]
mod tests {
    use super::stride_of;

    #[test]
    fn only_leaves_one_stride_apart_upwards_are_strided() {
        let at = |v: &[usize]| v.iter().map(|a| *a as *const u8).collect::<Vec<_>>();
        assert_eq!(stride_of(&at(&[1000, 1520, 2040, 2560])), Some(520));
        assert_eq!(stride_of(&at(&[1000, 1520, 2041])), None, "a gap");
        assert_eq!(stride_of(&at(&[2040, 1520, 1000])), None, "downwards");
        assert_eq!(stride_of(&at(&[1000, 1000])), None, "no stride");
        assert_eq!(stride_of(&at(&[1000])), None, "one leaf");
        assert_eq!(stride_of(&at(&[])), None, "none");
    }
}
