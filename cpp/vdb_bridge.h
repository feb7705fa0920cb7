// The only C++ in nulltrack: a thin layer over OpenVDB 10, bound to Rust with cxx.
// This header names no OpenVDB type (pimpl), so the cxx-generated code compiles fast;
// everything that includes OpenVDB lives in vdb_bridge.cc.
#pragma once
#include "rust/cxx.h"
#include <memory>

namespace nulltrack {

struct FileInfo;
struct Vec3d;
struct ValueRange;

// An opened, fully loaded .vdb file.
class VdbFile {
public:
    struct Impl;
    explicit VdbFile(std::unique_ptr<Impl> impl);
    ~VdbFile();
    FileInfo info() const;
    std::unique_ptr<class ScalarGrid> scalar_grid(rust::Str name) const;
    std::unique_ptr<Impl> impl;
};

// A read-only float grid (double grids are converted on load), shared by all threads.
class ScalarGrid {
public:
    struct Impl;
    explicit ScalarGrid(std::unique_ptr<Impl> impl);
    ~ScalarGrid();
    std::unique_ptr<class Sampler> new_sampler() const;
    ValueRange range_over_box(Vec3d world_min, Vec3d world_max) const;
    std::unique_ptr<Impl> impl;
};

// One thread's trilinear sampler: an accessor and a cached leaf over a shared ScalarGrid.
class Sampler {
public:
    struct Impl;
    explicit Sampler(std::unique_ptr<Impl> impl);
    ~Sampler();
    float sample(float x, float y, float z);
    void sample_many(rust::Slice<const float> xyz, rust::Slice<float> out);
    float sample_box_sampler(float x, float y, float z);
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
std::unique_ptr<VdbFile> open_vdb(rust::Str path);
std::unique_ptr<VdbWriter> new_vdb_writer();

} // namespace nulltrack
