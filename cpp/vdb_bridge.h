// The only C++ in nulltrack, bound to Rust with cxx: OpenVDB 10 opens, lists, bounds and
// writes grids, and nulltrack's own reader of a float grid's leaves (vdb_bridge.cc) reads
// them straight into a compact store at full, half or fp8 precision, which the Rust side's
// flat index reads. This header names no OpenVDB type (pimpl), so the cxx-generated code
// compiles fast; everything that includes OpenVDB lives in vdb_bridge.cc.
#pragma once
#include "rust/cxx.h"
#include <memory>

namespace nulltrack {

struct FileInfo;
struct Vec3d;
struct ValueRange;
struct TreeInventory;
enum class ReadMode : uint8_t;
enum class Precision : uint8_t;

// An opened .vdb file: every grid loaded, or only those asked for.
class VdbFile {
public:
    struct Impl;
    explicit VdbFile(std::unique_ptr<Impl> impl);
    ~VdbFile();
    FileInfo info(bool ranges) const;
    rust::Vec<rust::String> resident_grids() const;
    std::unique_ptr<class ScalarGrid> scalar_grid(rust::Str name) const;
    std::unique_ptr<class ScalarGrid> component_grid(rust::Str name, uint8_t component) const;
    std::unique_ptr<Impl> impl;
};

// A read-only float grid (double grids are converted on load), shared by all threads; its
// leaf values in OpenVDB's leaves or, for a float grid read by nulltrack, in a store of its
// own at full or half precision.
class ScalarGrid {
public:
    struct Impl;
    explicit ScalarGrid(std::unique_ptr<Impl> impl);
    ~ScalarGrid();
    std::unique_ptr<class BoxSampler> box_sampler() const;
    ValueRange range_over_box(Vec3d world_min, Vec3d world_max) const;
    // The tree's leaves (origin, buffer address) and non-background tiles, its background
    // and world-to-index map: what the Rust side's flat index is built from.
    TreeInventory inventory() const;
    Vec3d world_to_index(Vec3d world) const;
    std::unique_ptr<Impl> impl;
};

// One thread's OpenVDB BoxSampler (trilinear, world space) over a shared ScalarGrid.
class BoxSampler {
public:
    struct Impl;
    explicit BoxSampler(std::unique_ptr<Impl> impl);
    ~BoxSampler();
    float sample(float x, float y, float z);
    std::unique_ptr<Impl> impl;
};

// Builds fog volumes (stored as float, half or double) and writes them to one .vdb file.
class VdbWriter {
public:
    struct Impl;
    explicit VdbWriter(std::unique_ptr<Impl> impl);
    ~VdbWriter();
    void add_grid(rust::Str name, rust::Slice<const double> index_to_world, rust::Str storage);
    void set_block(rust::Slice<const int32_t> origin, rust::Slice<const int32_t> dims,
                   rust::Slice<const float> values);
    void set_metadata(rust::Str key, rust::Str value);
    void write(rust::Str path);
    std::unique_ptr<Impl> impl;
};

void initialize();
std::unique_ptr<VdbFile> open_vdb(rust::Str path, rust::Slice<const rust::String> only, bool all,
                                  ReadMode mode, Precision precision);
std::unique_ptr<VdbWriter> new_vdb_writer();

} // namespace nulltrack
