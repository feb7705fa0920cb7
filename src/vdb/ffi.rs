//! The cxx bridge to `cpp/vdb_bridge.{h,cc}`. Only `crate::vdb` uses these items.

#[cxx::bridge(namespace = "nulltrack")]
pub(super) mod bridge {
    #[derive(Clone, Copy, Debug, PartialEq)]
    struct Vec3d {
        x: f64,
        y: f64,
        z: f64,
    }

    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    struct Coord3 {
        x: i32,
        y: i32,
        z: i32,
    }

    #[derive(Clone, Copy, Debug, PartialEq)]
    struct ValueRange {
        min: f64,
        max: f64,
    }

    /// A leaf node: its origin (index space) and the address of its 512 values (z fastest):
    /// floats, the bits of halves, or an Fp8 leaf (offset and scale as two floats, then 512
    /// codes of a byte), as the tree holds them.
    #[derive(Clone, Copy, Debug)]
    struct LeafRef {
        origin: Coord3,
        data: usize,
    }

    /// A tile whose value is not the background: its first voxel and edge (8, 128 or 4096).
    #[derive(Clone, Copy, Debug)]
    struct TileRef {
        min: Coord3,
        edge: i32,
        /// As held (rounded to half where the tree is half), and its half's bits (0 if not).
        value: f32,
        bits: u16,
    }

    #[derive(Clone, Debug)]
    struct TreeInventory {
        /// How the leaves hold their values: `Full` (floats), `Half` (halves' bits) or `Fp8`.
        held: Precision,
        background: f32,
        background_bits: u16,
        linear: bool,
        /// Rows of the 3x4 world-to-index matrix (column vectors); empty if not linear.
        world_to_index: Vec<f64>,
        leaves: Vec<LeafRef>,
        tiles: Vec<TileRef>,
    }

    /// How a file's grids are read: by OpenVDB's own reader; checked only (topology, and
    /// each leaf's record walked for its sizes, no values read: what the checking child
    /// does); or walked, then the values read in parallel by OpenVDB's decoder.
    #[repr(u8)]
    enum ReadMode {
        OpenVdb,
        Check,
        Parallel,
    }

    /// How a float grid read by `ReadMode::Parallel` holds its values: full precision, half
    /// (refused where a value would overflow), half where every value fits (else full), 8
    /// bits a value over each leaf's range (NanoVDB's Fp8; refused where a value is not
    /// finite), or Fp8 where every value is finite (else as `HalfIfFits`).
    #[derive(Debug)]
    #[repr(u8)]
    enum Precision {
        Full,
        Half,
        HalfIfFits,
        Fp8,
        Fp8IfFits,
    }

    #[derive(Clone, Debug)]
    struct MetaEntry {
        key: String,
        type_name: String,
        value: String,
    }

    #[derive(Clone, Debug)]
    struct GridInfo {
        name: String,
        value_type: String,
        stored_as_half: bool,
        grid_class: String,
        voxel_size: Vec3d,
        /// OpenVDB's index-to-world matrix, row-major, acting on row vectors.
        index_to_world: Vec<f64>,
        linear: bool,
        active_voxels: u64,
        empty: bool,
        index_min: Coord3,
        index_max: Coord3,
        world_min: Vec3d,
        world_max: Vec3d,
        has_range: bool,
        range: ValueRange,
        metadata: Vec<MetaEntry>,
    }

    #[derive(Clone, Debug)]
    struct FileInfo {
        path: String,
        version: String,
        grids: Vec<GridInfo>,
        metadata: Vec<MetaEntry>,
    }

    unsafe extern "C++" {
        include!("nulltrack/cpp/vdb_bridge.h");

        type VdbFile;
        type ScalarGrid;
        type BoxSampler;
        type VdbWriter;

        fn initialize();
        /// Every grid if `all`, else only the grids named in `only`.
        fn open_vdb(
            path: &str,
            only: &[String],
            all: bool,
            mode: ReadMode,
            precision: Precision,
        ) -> Result<UniquePtr<VdbFile>>;
        /// The listing; each float or double grid's value range only if `ranges`.
        fn info(self: &VdbFile, ranges: bool) -> Result<FileInfo>;
        /// The names of the grids read into memory.
        fn resident_grids(self: &VdbFile) -> Vec<String>;
        fn scalar_grid(self: &VdbFile, name: &str) -> Result<UniquePtr<ScalarGrid>>;
        fn component_grid(
            self: &VdbFile,
            name: &str,
            component: u8,
        ) -> Result<UniquePtr<ScalarGrid>>;

        fn box_sampler(self: &ScalarGrid) -> Result<UniquePtr<BoxSampler>>;
        fn range_over_box(self: &ScalarGrid, lo: Vec3d, hi: Vec3d) -> Result<ValueRange>;
        fn inventory(self: &ScalarGrid) -> TreeInventory;
        fn world_to_index(self: &ScalarGrid, world: Vec3d) -> Vec3d;

        fn sample(self: Pin<&mut BoxSampler>, x: f32, y: f32, z: f32) -> f32;

        fn new_vdb_writer() -> UniquePtr<VdbWriter>;
        fn add_grid(
            self: Pin<&mut VdbWriter>,
            name: &str,
            index_to_world: &[f64],
            storage: &str,
        ) -> Result<()>;
        fn set_block(
            self: Pin<&mut VdbWriter>,
            origin: &[i32],
            dims: &[i32],
            values: &[f32],
        ) -> Result<()>;
        fn set_metadata(self: Pin<&mut VdbWriter>, key: &str, value: &str);
        fn write(self: Pin<&mut VdbWriter>, path: &str) -> Result<()>;
    }
}

// SAFETY: a ScalarGrid is immutable after loading and only read through per-thread
// accessors, so it may be shared. A BoxSampler owns its accessor and is used by one thread
// at a time (it is Send, not Sync). A VdbFile is immutable after loading.
unsafe impl Send for bridge::ScalarGrid {}
unsafe impl Sync for bridge::ScalarGrid {}
unsafe impl Send for bridge::BoxSampler {}
unsafe impl Send for bridge::VdbFile {}
unsafe impl Sync for bridge::VdbFile {}
