//! The safe Rust face of the OpenVDB bridge: open files, list their grids, sample float grids
//! from many threads, bound a grid over a box from its tree, and write fog volumes.
//! Nothing outside this module sees a C++ type.

pub mod export;
mod ffi;
mod flat;
pub(crate) mod guard;
pub mod info;
mod precision;

pub use guard::{Check, check_files_with, fork_checker};
pub use precision::Precision;

use anyhow::{Context, Result, bail};
use cxx::UniquePtr;
use glam::{DMat4, IVec3, Vec3};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Once};

use ffi::bridge;
pub use ffi::bridge::{Coord3, FileInfo, GridInfo, MetaEntry};
use flat::FlatTree;
pub use flat::{Sampler, half_to_f32};

fn initialize() {
    static INIT: Once = Once::new();
    INIT.call_once(bridge::initialize);
}

fn path_str(path: &Path) -> Result<&str> {
    path.to_str()
        .with_context(|| format!("{}: path is not valid UTF-8", path.display()))
}

impl GridInfo {
    /// The grid's index-to-world map as a column-vector matrix (world = M * [i j k 1]).
    pub fn index_to_world(&self) -> DMat4 {
        let mut m = [0.0; 16];
        m.copy_from_slice(&self.index_to_world[..16]);
        // OpenVDB's row-major rows for row vectors are glam's columns for column vectors.
        DMat4::from_cols_array(&m)
    }

    /// The world-space box of the active voxels (empty grids: an inverted box).
    pub fn world_bounds(&self) -> (Vec3, Vec3) {
        let v = |p: bridge::Vec3d| Vec3::new(p.x as f32, p.y as f32, p.z as f32);
        if self.empty {
            (Vec3::INFINITY, Vec3::NEG_INFINITY)
        } else {
            (v(self.world_min), v(self.world_max))
        }
    }

    pub fn is_scalar(&self) -> bool {
        matches!(self.value_type.as_str(), "float" | "double")
    }

    /// A vec3 of floats or doubles (velocity, colour).
    pub fn is_vec3(&self) -> bool {
        matches!(self.value_type.as_str(), "vec3s" | "vec3d")
    }

    /// The value type as a reader sees it: half-stored floats are read as float.
    pub fn type_label(&self) -> String {
        if self.stored_as_half {
            format!("{} (half)", self.value_type)
        } else {
            self.value_type.clone()
        }
    }
}

/// An opened `.vdb` file: every grid read, or only the grids asked for.
pub struct VdbFile {
    path: PathBuf,
    inner: UniquePtr<bridge::VdbFile>,
}

/// Runs `f` with standard output sent to standard error. OpenVDB's logger writes its
/// warnings (an unsupported file version, say) to standard output, where the commands' own
/// output goes (`info --json` must stay JSON). Calls are serialised: the redirection is the
/// process's.
fn warnings_to_stderr<T>(f: impl FnOnce() -> T) -> T {
    static STDOUT: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _held = STDOUT.lock().unwrap_or_else(|e| e.into_inner());
    use std::io::Write;
    let _ = std::io::stdout().flush();
    let _swap = StdoutSwap::to_stderr();
    f()
}

/// Standard output sent to standard error until dropped (on a panic too); nothing is
/// swapped if the descriptor cannot be saved.
struct StdoutSwap(libc::c_int);

impl StdoutSwap {
    fn to_stderr() -> StdoutSwap {
        // SAFETY: descriptor calls on the process's own standard streams. C's buffered output
        // (where OpenVDB's std::cout lands) is flushed first; the saved copy is close-on-exec,
        // so a child started meanwhile does not inherit it.
        unsafe {
            libc::fflush(std::ptr::null_mut());
            let saved = libc::fcntl(1, libc::F_DUPFD_CLOEXEC, 3);
            if saved >= 0 {
                libc::dup2(2, 1);
            }
            StdoutSwap(saved)
        }
    }
}

impl Drop for StdoutSwap {
    fn drop(&mut self) {
        if self.0 < 0 {
            return;
        }
        // SAFETY: as above; `self.0` is the descriptor saved by `to_stderr`.
        unsafe {
            libc::fflush(std::ptr::null_mut());
            libc::dup2(self.0, 1);
            libc::close(self.0);
        }
    }
}

/// Which reader reads a file's values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reader {
    /// Ours: every leaf's record walked and its sizes checked, then the values decoded in
    /// parallel (OpenVDB's decoder, each thread a run of records read with one call), a
    /// float grid's into a store of ours at the precision given.
    Nulltrack(Precision),
    /// OpenVDB's own reader (serial): the baseline of `bench load` and of the tests.
    OpenVdb,
}

impl Reader {
    fn mode(self) -> (bridge::ReadMode, Precision) {
        match self {
            Reader::Nulltrack(p) => (bridge::ReadMode::Parallel, p),
            Reader::OpenVdb => (bridge::ReadMode::OpenVdb, Precision::Full),
        }
    }
}

impl VdbFile {
    /// Opens the file and reads every grid, at full precision.
    pub fn open(path: &Path) -> Result<Self> {
        Self::read(path, None, Reader::Nulltrack(Precision::Full).mode(), true)
    }

    /// Opens the file and reads only the grids named (OpenVDB's other grids are skipped on
    /// disk, never in memory), float grids at `precision`; the rest are known by name.
    pub fn open_grids(path: &Path, grids: &[String], precision: Precision) -> Result<Self> {
        Self::read(path, Some(grids), Reader::Nulltrack(precision).mode(), true)
    }

    /// As [`open_grids`](Self::open_grids) (every grid if `grids` is `None`), by `reader`,
    /// and without the checking child: for benchmarks and tests, of files known to be sound.
    pub fn open_unchecked(path: &Path, grids: Option<&[String]>, reader: Reader) -> Result<Self> {
        Self::read(path, grids, reader.mode(), false)
    }

    /// What the checking child does (`check-vdb`): reads the grids' structure and walks
    /// every leaf's record for its sizes, reading no values (grids whose leaves are not of
    /// the chunked kind, and files older than OpenVDB's node-mask compression, are read
    /// whole). Fails as the file would fail to open.
    pub fn check(path: &Path, grids: Option<&[String]>) -> Result<()> {
        Self::read(
            path,
            grids,
            (bridge::ReadMode::Check, Precision::Full),
            false,
        )
        .map(drop)
    }

    /// Reads `grids` (all if `None`) in `mode`, float grids at `precision`, after the
    /// checking child where `checked`.
    fn read(
        path: &Path,
        grids: Option<&[String]>,
        (mode, precision): (bridge::ReadMode, Precision),
        checked: bool,
    ) -> Result<Self> {
        if !path.exists() {
            bail!("{}: no such file", path.display());
        }
        if path.is_dir() {
            bail!("{}: is a directory, expected a .vdb file", path.display());
        }
        // A pipe or a device would block or never end.
        if !path.is_file() {
            bail!(
                "{}: not a regular file (a pipe or a device), expected a .vdb file",
                path.display()
            );
        }
        initialize();
        if checked {
            guard::check_in_child("check-vdb", path, grids)?;
        }
        let name = path_str(path)?;
        let inner = warnings_to_stderr(|| {
            bridge::open_vdb(
                name,
                grids.unwrap_or(&[]),
                grids.is_none(),
                mode,
                precision.bridge(),
            )
        })
        .map_err(|e| anyhow::anyhow!("{}", e.what()))?;
        Ok(Self {
            path: path.to_path_buf(),
            inner,
        })
    }

    /// The names of the grids read into memory.
    pub fn resident_grids(&self) -> Vec<String> {
        self.inner.resident_grids()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's listing, with each float or double grid's value range (a pass over its
    /// values).
    pub fn info(&self) -> Result<FileInfo> {
        self.inner
            .info(true)
            .map_err(|e| anyhow::anyhow!("{}", e.what()))
    }

    /// The listing of one grid, by name, without its value range (`has_range` false).
    pub fn grid_info(&self, name: &str) -> Result<GridInfo> {
        self.inner
            .info(false)
            .map_err(|e| anyhow::anyhow!("{}", e.what()))?
            .grids
            .into_iter()
            .find(|g| g.name == name)
            .with_context(|| format!("{}: no grid named '{name}'", self.path.display()))
    }

    /// A float or double grid to sample as a density. Names the grids that do exist when
    /// `name` is not one of them, and says why a vec3, bool or level-set grid is refused.
    pub fn scalar_grid(&self, name: &str) -> Result<ScalarGrid> {
        let inner = self
            .inner
            .scalar_grid(name)
            .map_err(|e| anyhow::anyhow!("{}", e.what()))?;
        Ok(ScalarGrid::new(inner))
    }

    /// Channel `component` (0, 1, 2) of a vec3 grid (a colour, `Cd`), as a float grid.
    pub fn component_grid(&self, name: &str, component: u8) -> Result<ScalarGrid> {
        let inner = self
            .inner
            .component_grid(name, component)
            .map_err(|e| anyhow::anyhow!("{}", e.what()))?;
        Ok(ScalarGrid::new(inner))
    }
}

/// A read-only float grid shared by every thread; sample it through a per-thread [`Sampler`].
#[derive(Clone)]
pub struct ScalarGrid {
    inner: Arc<UniquePtr<bridge::ScalarGrid>>,
    flat: Arc<FlatTree>,
}

impl ScalarGrid {
    fn new(inner: UniquePtr<bridge::ScalarGrid>) -> ScalarGrid {
        let inner = Arc::new(inner);
        ScalarGrid {
            flat: Arc::new(FlatTree::new(inner.clone())),
            inner,
        }
    }

    /// How its values are held: full, half or fp8 (`Auto` never).
    pub fn precision(&self) -> Precision {
        self.flat.precision()
    }

    /// A sampler over the grid's flat tree, for one thread.
    pub fn sampler(&self) -> Sampler {
        Sampler::new(self.flat.clone())
    }

    /// OpenVDB's own sampler over the grid (a copy of it with its values as held, where
    /// nulltrack holds them).
    pub fn box_sampler(&self) -> Result<BoxSampler> {
        let inner = (self.inner.box_sampler()).map_err(|e| anyhow::anyhow!("{}", e.what()))?;
        Ok(BoxSampler { inner })
    }

    /// The minimum and maximum of every value a trilinear lookup inside the world box can
    /// read, from the tree's leaves and tiles overlapping it (widened by the stencil).
    pub fn range_over_box(&self, lo: Vec3, hi: Vec3) -> Result<(f32, f32)> {
        let v = |p: Vec3| bridge::Vec3d {
            x: p.x as f64,
            y: p.y as f64,
            z: p.z as f64,
        };
        let r = self
            .inner
            .range_over_box(v(lo), v(hi))
            .map_err(|e| anyhow::anyhow!("{}", e.what()))?;
        Ok((r.min as f32, r.max as f32))
    }

    /// The part of the world box `lo..hi` that holds positive values (to the nearest
    /// thousandth of the box, widened by the trilinear stencil), `None` if none does: each
    /// face moved in by bisection on the tree's range over the slab it leaves behind. A grid
    /// stored dense (every voxel active) with its smoke in a corner frames the smoke.
    pub fn positive_bounds(&self, lo: Vec3, hi: Vec3) -> Result<Option<(Vec3, Vec3)>> {
        if self.range_over_box(lo, hi)?.1 <= 0.0 {
            return Ok(None);
        }
        let (mut a, mut b) = (lo, hi);
        for axis in 0..3 {
            for from_low in [true, false] {
                // The face's position t: the slab between the face and t holds nothing.
                let (mut empty, mut full) = if from_low {
                    (lo[axis], hi[axis])
                } else {
                    (hi[axis], lo[axis])
                };
                for _ in 0..10 {
                    let t = 0.5 * (empty + full);
                    let (mut s0, mut s1) = (lo, hi);
                    if from_low {
                        s1[axis] = t;
                    } else {
                        s0[axis] = t;
                    }
                    if self.range_over_box(s0, s1)?.1 > 0.0 {
                        full = t;
                    } else {
                        empty = t;
                    }
                }
                if from_low {
                    a[axis] = empty;
                } else {
                    b[axis] = empty;
                }
            }
        }
        Ok(Some((a, b)))
    }
}

/// OpenVDB's own `BoxSampler` through an accessor (one thread's): the baseline of `bench
/// lookups` and the reference the flat tree's lookups match.
pub struct BoxSampler {
    inner: UniquePtr<bridge::BoxSampler>,
}

impl BoxSampler {
    pub fn sample(&mut self, p: Vec3) -> f32 {
        self.inner.pin_mut().sample(p.x, p.y, p.z)
    }
}

/// How a written grid stores its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Storage {
    #[default]
    Float,
    /// 16-bit floats on disk, read back as float: half the file size.
    Half,
    Double,
}

impl Storage {
    pub const ALL: [Storage; 3] = [Storage::Float, Storage::Half, Storage::Double];

    pub fn as_str(self) -> &'static str {
        match self {
            Storage::Float => "float",
            Storage::Half => "half",
            Storage::Double => "double",
        }
    }
}

impl std::str::FromStr for Storage {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Storage, String> {
        Storage::ALL
            .into_iter()
            .find(|v| v.as_str() == s)
            .ok_or_else(|| format!("'{s}': expected float, half or double"))
    }
}

/// Writes fog volumes (sparse, blosc-compressed) to one `.vdb` file.
pub struct VdbWriter {
    inner: UniquePtr<bridge::VdbWriter>,
}

impl Default for VdbWriter {
    fn default() -> Self {
        initialize();
        Self {
            inner: bridge::new_vdb_writer(),
        }
    }
}

impl VdbWriter {
    /// Starts a new fog volume; the following [`set_block`](Self::set_block) calls fill it.
    pub fn add_grid(&mut self, name: &str, index_to_world: DMat4, storage: Storage) -> Result<()> {
        self.inner
            .pin_mut()
            .add_grid(name, &index_to_world.to_cols_array(), storage.as_str())
            .map_err(|e| anyhow::anyhow!("{}", e.what()))
    }

    /// Sets the voxels of the box `origin .. origin + dims` (z fastest); zeros stay inactive.
    pub fn set_block(&mut self, origin: IVec3, dims: IVec3, values: &[f32]) -> Result<()> {
        self.inner
            .pin_mut()
            .set_block(&origin.to_array(), &dims.to_array(), values)
            .map_err(|e| anyhow::anyhow!("{}", e.what()))
    }

    pub fn set_metadata(&mut self, key: &str, value: &str) {
        self.inner.pin_mut().set_metadata(key, value);
    }

    /// Writes atomically: to a temporary file beside `path`, then renamed over it.
    pub fn write(mut self, path: &Path) -> Result<()> {
        crate::files::atomic::write_atomic(path, |tmp| {
            self.inner
                .pin_mut()
                .write(path_str(tmp)?)
                .map_err(|e| anyhow::anyhow!("{}", e.what()))
        })
    }
}
