// OpenVDB side of the bridge. Every entry point catches OpenVDB's exceptions and rethrows
// them as std::runtime_error naming the file and the grid; cxx turns those into Rust errors
// (a bridge function without Result would terminate the process instead).
#include "nulltrack/cpp/vdb_bridge.h"
#include "nulltrack/src/vdb/ffi.rs.h"

#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <openvdb/io/Archive.h>
#include <openvdb/io/GridDescriptor.h>
#include <openvdb/tools/Count.h>
#include <openvdb/tools/Interpolation.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <immintrin.h>
#include <atomic>
#include <map>
#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>
#include <cstring>
#include <fstream>
#include <set>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace nulltrack {

using openvdb::Coord;
using openvdb::CoordBBox;
using openvdb::FloatGrid;
using openvdb::GridBase;
using openvdb::VersionId;
namespace io = openvdb::io;

namespace {

std::string str(rust::Str s) { return std::string(s.data(), s.size()); }

[[noreturn]] void fail(const std::string& where, const std::exception& e) {
    throw std::runtime_error(where + ": " + e.what());
}

// What we refuse ourselves, as opposed to what OpenVDB throws.
struct Refusal : std::runtime_error {
    using std::runtime_error::runtime_error;
};

// Names and metadata come from the file: bytes that are not UTF-8 become U+FFFD instead of
// failing the whole read.
rust::String text(const std::string& s) { return rust::String::lossy(s); }

rust::Vec<MetaEntry> metadata_of(const openvdb::MetaMap& meta) {
    rust::Vec<MetaEntry> out;
    for (auto it = meta.beginMeta(); it != meta.endMeta(); ++it) {
        if (!it->second) continue;
        out.push_back(
            MetaEntry{text(it->first), text(it->second->typeName()), text(it->second->str())});
    }
    return out;
}

// An array of n T's in memory mapped for it, which the kernel may back by pages of 2 MiB
// (transparent huge pages, asked for by madvise), zero-filled: each page is faulted in (and
// placed) by the first thread that writes it. A render's lookups wander over a large grid's
// values: in pages of 4 KiB nearly every one missed the TLB as well as the cache.
struct Unmap {
    size_t bytes = 0;
    void operator()(void* p) const { ::munmap(p, bytes); }
};
template <typename T> using Pages = std::unique_ptr<T[], Unmap>;
template <typename T> Pages<T> pages(size_t n) {
    const size_t bytes = std::max<size_t>(n * sizeof(T), 1);
    void* p = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) throw std::bad_alloc();
    ::madvise(p, bytes, MADV_HUGEPAGE);  // advice: refused or ignored, the pages stay small
    return Pages<T>(static_cast<T*>(p), Unmap{bytes});
}

// A float grid's leaf values held by nulltrack rather than in OpenVDB's leaf buffers, which
// stay unallocated (the tree holds the topology, the tiles and the transform): leaf i's 512
// values (z fastest), i being the leaf's transient data (its place in the file's leaf order),
// with the range of its finite values as held. Held as floats (`Full`), halves (`Half`), or
// NanoVDB's Fp8 (`Fp8`: per leaf an offset and a scale, then 512 codes of a byte, value =
// offset + scale * code, the codes spanning the leaf's own range).
struct LeafStore {
    struct Range {
        float lo, hi;
    };
    static constexpr size_t FP8_BYTES = 8 + 512;
    Precision kind = Precision::Full;
    // Filled by the decoding threads (`pages`: no thread zeroes them first); one of the
    // three is allocated.
    Pages<float> full;
    Pages<uint16_t> halves;
    Pages<unsigned char> fp8;
    std::unique_ptr<Range[]> ranges;
    // Set when a finite value became infinite in half precision.
    std::atomic<bool> overflow{false};
    // Set when a leaf held a NaN or an infinity, which Fp8 cannot.
    std::atomic<bool> nonfinite{false};

    void allocate(size_t leaves, Precision k) {
        kind = k;
        full.reset();
        halves.reset();
        fp8.reset();
        switch (k) {
        case Precision::Half: halves = pages<uint16_t>(leaves * 512); break;
        case Precision::Fp8: fp8 = pages<unsigned char>(leaves * FP8_BYTES); break;
        default: full = pages<float>(leaves * 512);
        }
        ranges.reset(new Range[leaves]);
        overflow = nonfinite = false;
    }
    const void* data(openvdb::Index32 i) const {
        switch (kind) {
        case Precision::Half: return halves.get() + size_t(i) * 512;
        case Precision::Fp8: return fp8.get() + size_t(i) * FP8_BYTES;
        default: return full.get() + size_t(i) * 512;
        }
    }
    // A value as this store holds it (a tile's, the background: Fp8 holds those exactly).
    float held(float v) const {
        return kind == Precision::Half ? float(openvdb::math::half(v)) : v;
    }
    // A half's bits as a float, exactly, as the renderer widens them (src/vdb/flat.rs,
    // `half_to_f32`), without Imath's table.
    static float widen(uint16_t h) {
        auto f = [](uint32_t b) { float v; std::memcpy(&v, &b, 4); return v; };
        auto b = [](float v) { uint32_t u; std::memcpy(&u, &v, 4); return u; };
        const uint32_t sign = uint32_t(h & 0x8000u) << 16, moved = uint32_t(h & 0x7fffu) << 13;
        const uint32_t exponent = moved & 0x0f800000u, normal = moved + (112u << 23);
        const uint32_t subnormal = b(f(normal + (1u << 23)) - f(113u << 23));
        const uint32_t bits = exponent == 0x0f800000u ? normal + (112u << 23)
                              : exponent == 0         ? subnormal
                                                      : normal;
        return f(bits | sign);
    }
    static float fp8_value(float offset, float scale, unsigned char code) {
        return offset + scale * float(code);
    }
    // An Fp8 leaf's offset and scale.
    std::pair<float, float> fp8_header(size_t i) const {
        float h[2];
        std::memcpy(h, fp8.get() + i * FP8_BYTES, 8);
        return {h[0], h[1]};
    }
    // Leaf i's value n as a float (for Fp8 in the order of operations the renderer uses).
    float at(size_t i, int n) const {
        switch (kind) {
        case Precision::Half: return widen(halves[i * 512 + n]);
        case Precision::Fp8: {
            const auto [offset, scale] = fp8_header(i);
            return fp8_value(offset, scale, fp8[i * FP8_BYTES + 8 + n]);
        }
        default: return full[i * 512 + n];
        }
    }
    // Leaf i's decoded values, converted to the store's precision, and their range as held.
    void put(size_t i, const float* v) {
        const Finite f = finite_range(v);
        float lo = f.lo, hi = f.hi;
        if (kind == Precision::Half) {
            to_half(v, halves.get() + i * 512);
            // Rounding is monotonic: the held range is the range rounded, unless a value
            // overflowed (the grid is then refused or read again at full precision).
            if (lo <= hi) {
                lo = float(openvdb::math::half(lo));
                hi = float(openvdb::math::half(hi));
                if (!std::isfinite(lo) || !std::isfinite(hi)) overflow = true;
            }
        } else if (kind == Precision::Fp8) {
            if (lo > hi) lo = hi = 0;  // nothing finite
            const float scale = (hi - lo) / 255.0f;
            if (!f.all || !std::isfinite(scale)) nonfinite = true;  // refused by the caller
            const float offset = lo, inverse = scale > 0 ? 1.0f / scale : 0.0f;
            unsigned char* leaf = fp8.get() + i * FP8_BYTES;
            std::memcpy(leaf, &offset, 4);
            std::memcpy(leaf + 4, &scale, 4);
            const auto [code_lo, code_hi] = to_codes(v, offset, inverse, leaf + 8);
            // offset + scale * code is monotonic in the code (scale >= 0); a leaf whose
            // range reaches float's limit may round to infinity there.
            lo = fp8_value(offset, scale, code_lo);
            hi = fp8_value(offset, scale, code_hi);
            if (!std::isfinite(lo) || !std::isfinite(hi)) nonfinite = true;
        }
        ranges[i] = Range{lo, hi};
    }

    // A leaf's range of finite values, and whether all are finite, in eight lanes the
    // compiler vectorises (|f| <= max fails for NaN and infinities).
    struct Finite {
        float lo, hi;
        bool all;
    };
    static Finite finite_range(const float* v) {
        constexpr int L = 8;
        const float big = std::numeric_limits<float>::max(), inf = std::numeric_limits<float>::infinity();
        float lo[L], hi[L];
        int bad[L];
        for (int j = 0; j < L; ++j) lo[j] = inf, hi[j] = -inf, bad[j] = 0;
        for (int n = 0; n < 512; n += L)
            for (int j = 0; j < L; ++j) {
                const float f = v[n + j];
                const bool ok = std::fabs(f) <= big;
                const float a = ok ? f : inf, b = ok ? f : -inf;
                lo[j] = a < lo[j] ? a : lo[j];
                hi[j] = b > hi[j] ? b : hi[j];
                bad[j] |= !ok;
            }
        Finite r{inf, -inf, true};
        for (int j = 0; j < L; ++j) {
            r.lo = std::min(r.lo, lo[j]);
            r.hi = std::max(r.hi, hi[j]);
            r.all &= !bad[j];
        }
        return r;
    }

    // 512 values as Fp8 codes, (v - offset) * inverse to the nearest code (ties to even, the
    // default rounding mode), clamped to [0, 255], a NaN (in a refused grid) to 0; and the
    // smallest and largest code. Sixteen at a time in SSE2 (x86-64's baseline): a scalar
    // loop here was three quarters of decoding a grid to fp8.
    static std::pair<unsigned char, unsigned char> to_codes(const float* v, float offset,
                                                            float inverse, unsigned char* out) {
        const __m128 off = _mm_set1_ps(offset), inv = _mm_set1_ps(inverse);
        const __m128 zero = _mm_setzero_ps(), top = _mm_set1_ps(255.0f);
        __m128i lo = _mm_set1_epi8(char(0xff)), hi = _mm_setzero_si128();
        for (int n = 0; n < 512; n += 16) {
            __m128i q[4];
            for (int j = 0; j < 4; ++j) {
                const __m128 c = _mm_mul_ps(_mm_sub_ps(_mm_loadu_ps(v + n + 4 * j), off), inv);
                // maxps returns its second operand where the first is NaN.
                q[j] = _mm_cvtps_epi32(_mm_min_ps(_mm_max_ps(c, zero), top));
            }
            const __m128i codes =
                _mm_packus_epi16(_mm_packs_epi32(q[0], q[1]), _mm_packs_epi32(q[2], q[3]));
            _mm_storeu_si128(reinterpret_cast<__m128i*>(out + n), codes);
            lo = _mm_min_epu8(lo, codes);
            hi = _mm_max_epu8(hi, codes);
        }
        return {min_lane(lo, 16), max_lane(hi, 16)};
    }
    // The smallest (largest) of the first `n` bytes of `v`.
    static unsigned char min_lane(__m128i v, int n) {
        unsigned char b[16];
        _mm_storeu_si128(reinterpret_cast<__m128i*>(b), v);
        return *std::min_element(b, b + n);
    }
    static unsigned char max_lane(__m128i v, int n) {
        unsigned char b[16];
        _mm_storeu_si128(reinterpret_cast<__m128i*>(b), v);
        return *std::max_element(b, b + n);
    }

    // 512 floats as halves (to nearest, ties to even; overflow to infinity): by F16C where
    // the processor has it, else Imath's conversion (the same halves).
    __attribute__((target("avx,f16c"))) static void to_half_f16c(const float* v, uint16_t* out) {
        for (int n = 0; n < 512; n += 8) {
            const __m128i h = _mm256_cvtps_ph(_mm256_loadu_ps(v + n), _MM_FROUND_TO_NEAREST_INT);
            _mm_storeu_si128(reinterpret_cast<__m128i*>(out + n), h);
        }
    }
    static void to_half(const float* v, uint16_t* out) {
        static const bool f16c = __builtin_cpu_supports("f16c") && __builtin_cpu_supports("avx");
        if (f16c) return to_half_f16c(v, out);
        for (int n = 0; n < 512; ++n) out[n] = openvdb::math::half(v[n]).bits();
    }
};

// The range of a store-held float tree's active values (voxels and tiles), in parallel.
ValueRange active_range(const FloatGrid::TreeType& tree, const LeafStore& store) {
    std::vector<const FloatGrid::TreeType::LeafNodeType*> leaves;
    leaves.reserve(tree.leafCount());
    for (auto it = tree.cbeginLeaf(); it; ++it) leaves.push_back(&*it);
    using Pair = std::pair<float, float>;
    const float inf = std::numeric_limits<float>::infinity();
    auto merge = [](Pair a, Pair b) {
        return Pair{std::min(a.first, b.first), std::max(a.second, b.second)};
    };
    auto add = [](Pair& r, float v) {
        if (std::isfinite(v)) r = Pair{std::min(r.first, v), std::max(r.second, v)};
    };
    Pair r = tbb::parallel_reduce(
        tbb::blocked_range<size_t>(0, leaves.size()), Pair{inf, -inf},
        [&](const tbb::blocked_range<size_t>& b, Pair r) {
            for (size_t k = b.begin(); k != b.end(); ++k) {
                const size_t i = leaves[k]->transientData();
                for (auto on = leaves[k]->getValueMask().beginOn(); on; ++on)
                    add(r, store.at(i, int(on.pos())));
            }
            return r;
        },
        merge);
    auto tile = tree.cbeginValueOn();
    tile.setMaxDepth(tile.getLeafDepth() - 1);
    for (; tile; ++tile) add(r, store.held(*tile));
    return r.first <= r.second ? ValueRange{r.first, r.second} : ValueRange{0.0, 0.0};
}

GridInfo info_of(const GridBase& grid, bool ranges, const LeafStore* store) {
    GridInfo g;
    g.name = text(grid.getName());
    g.value_type = text(grid.valueType());
    g.stored_as_half = grid.saveFloatAsHalf();
    g.grid_class = text(GridBase::gridClassToString(grid.getGridClass()));
    const auto& xf = grid.transform();
    const auto vs = xf.voxelSize();
    g.voxel_size = Vec3d{vs.x(), vs.y(), vs.z()};
    g.linear = xf.isLinear();
    const auto m = xf.baseMap()->getAffineMap()->getMat4();
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) g.index_to_world.push_back(m(r, c));
    g.active_voxels = grid.activeVoxelCount();
    g.empty = grid.empty();
    const CoordBBox box = grid.evalActiveVoxelBoundingBox();
    g.index_min = Coord3{box.min().x(), box.min().y(), box.min().z()};
    g.index_max = Coord3{box.max().x(), box.max().y(), box.max().z()};
    if (!g.empty) {
        // World box = index box widened by half a voxel, mapped by the transform.
        const openvdb::BBoxd ibox(box.min().asVec3d() - 0.5, box.max().asVec3d() + 0.5);
        const openvdb::BBoxd wbox = xf.indexToWorld(ibox);
        g.world_min = Vec3d{wbox.min().x(), wbox.min().y(), wbox.min().z()};
        g.world_max = Vec3d{wbox.max().x(), wbox.max().y(), wbox.max().z()};
    }
    g.has_range = false;
    g.range = ValueRange{0.0, 0.0};
    if (ranges && !g.empty && store) {
        g.has_range = true;
        g.range = active_range(static_cast<const FloatGrid&>(grid).tree(), *store);
    } else if (ranges && !g.empty && grid.isType<FloatGrid>()) {
        const auto mm = openvdb::tools::minMax(static_cast<const FloatGrid&>(grid).tree());
        g.has_range = true;
        g.range = ValueRange{mm.min(), mm.max()};
    } else if (ranges && !g.empty && grid.isType<openvdb::DoubleGrid>()) {
        const auto mm =
            openvdb::tools::minMax(static_cast<const openvdb::DoubleGrid&>(grid).tree());
        g.has_range = true;
        g.range = ValueRange{mm.min(), mm.max()};
    }
    g.metadata = metadata_of(grid);
    return g;
}

// Range of every value a trilinear lookup inside `box` (index space) can read, from the
// tree's nodes that overlap it: leaves voxel by voxel, tiles as one value, no densifying.
struct RangeOverBox {
    CoordBBox box;
    // Where a float grid's leaf values are, if not in its leaves.
    const LeafStore* store = nullptr;
    float lo = std::numeric_limits<float>::infinity();
    float hi = -std::numeric_limits<float>::infinity();

    // Non-finite values are skipped: the renderer reads them as zero (and counts them).
    void add(float v) {
        if (!std::isfinite(v)) return;
        lo = std::min(lo, v);
        hi = std::max(hi, v);
    }

    // A tile's value or the background, as the grid's values are held.
    void add_held(float v) { add(store ? store->held(v) : v); }

    // A leaf wholly inside the box by its stored range; otherwise the voxels inside.
    void visit(const FloatGrid::TreeType::LeafNodeType& leaf) {
        CoordBBox b = leaf.getNodeBoundingBox();
        const CoordBBox whole = b;
        b.intersect(box);
        if (b.empty()) return;
        if (!store) return scan(leaf.buffer().data(), b);
        const size_t i = leaf.transientData();
        if (b == whole) {
            lo = std::min(lo, store->ranges[i].lo);
            hi = std::max(hi, store->ranges[i].hi);
        } else if (store->kind == Precision::Full) {
            scan(store->full.get() + i * 512, b);
        } else if (store->kind == Precision::Half) {
            scan([&](int n) { return LeafStore::widen(store->halves[i * 512 + n]); }, b);
        } else {
            scan_fp8(i, b);
        }
    }

    // An Fp8 leaf's smallest and largest codes in the box, as values (monotonic in the code):
    // a row of 8 codes (along z) at a time in SSE2, the codes outside the box masked to 255
    // for the smallest and to 0 for the largest. (A byte at a time, this loop was most of
    // building the 436M-voxel cloud's majorant.)
    void scan_fp8(size_t i, const CoordBBox& b) {
        const unsigned char* codes = store->fp8.get() + i * LeafStore::FP8_BYTES + 8;
        // 1 <= n and z0 + n <= 8: `b` is a non-empty part of this leaf (see `visit`).
        const int z0 = b.min().z() & 7, n = b.max().z() - b.min().z() + 1;
        const uint64_t keep = n == 8 ? ~uint64_t(0) : ((uint64_t(1) << (8 * n)) - 1) << (8 * z0);
        const __m128i in = _mm_cvtsi64_si128(int64_t(keep));
        const __m128i out = _mm_cvtsi64_si128(int64_t(~keep));
        __m128i low = _mm_set1_epi8(char(0xff)), high = _mm_setzero_si128();
        for (int x = b.min().x(); x <= b.max().x(); ++x)
            for (int y = b.min().y(); y <= b.max().y(); ++y) {
                const __m128i row = _mm_loadl_epi64(
                    reinterpret_cast<const __m128i*>(codes + (((x & 7) << 6) | ((y & 7) << 3))));
                low = _mm_min_epu8(low, _mm_or_si128(row, out));
                high = _mm_max_epu8(high, _mm_and_si128(row, in));
            }
        // Only the lower 8 bytes hold the rows' codes: only they are reduced.
        const unsigned char cl = LeafStore::min_lane(low, 8), ch = LeafStore::max_lane(high, 8);
        const auto [offset, scale] = store->fp8_header(i);
        lo = std::min(lo, LeafStore::fp8_value(offset, scale, cl));
        hi = std::max(hi, LeafStore::fp8_value(offset, scale, ch));
    }

    // Row by row along z (contiguous in the buffer), in a loop the compiler vectorises for
    // floats: comparisons are false for NaN, and infinities are kept out by the bounds.
    // `values` is a leaf's floats, or its value n as a function of n.
    template <typename T> static float get(T* const& d, int n) { return d[n]; }
    template <typename F> static float get(const F& value, int n) { return value(n); }
    template <typename Values> void scan(const Values& values, const CoordBBox& b) {
        const float big = std::numeric_limits<float>::max();
        float l = lo, h = hi;
        const int z0 = b.min().z() & 7, n = b.max().z() - b.min().z() + 1;
        for (int x = b.min().x(); x <= b.max().x(); ++x)
            for (int y = b.min().y(); y <= b.max().y(); ++y) {
                const int row = ((x & 7) << 6) | ((y & 7) << 3) | z0;
                for (int i = 0; i < n; ++i) {
                    const float v = get(values, row + i);
                    l = (v < l && v >= -big) ? v : l;
                    h = (v > h && v <= big) ? v : h;
                }
            }
        lo = l;
        hi = h;
    }

    // Only the child slots that overlap the box: iterating every tile of a 32^3 node
    // would cost tens of microseconds per query.
    template <typename NodeT> void visit(const NodeT& node) {
        using Child = typename NodeT::ChildNodeType;
        CoordBBox b = node.getNodeBoundingBox();
        b.intersect(box);
        if (b.empty()) return;
        const Coord lo = (b.min() - node.origin()) >> Child::TOTAL;
        const Coord hi = (b.max() - node.origin()) >> Child::TOTAL;
        for (int x = lo.x(); x <= hi.x(); ++x)
            for (int y = lo.y(); y <= hi.y(); ++y)
                for (int z = lo.z(); z <= hi.z(); ++z) {
                    const openvdb::Index n =
                        (x << (2 * NodeT::LOG2DIM)) | (y << NodeT::LOG2DIM) | z;
                    if (node.isChildMaskOn(n)) visit(*node.getTable()[n].getChild());
                    else add_held(node.getTable()[n].getValue());
                }
    }

    // The root's entries are disjoint; where they do not cover the box, lookups read the
    // background. A box that spans fewer root slots than the root has entries (a grid of
    // tens of thousands of root tiles, asked about one majorant cell) looks up its slots;
    // otherwise the entries are walked.
    void visit_root(const FloatGrid::TreeType::RootNodeType& root) {
        using Child = FloatGrid::TreeType::RootNodeType::ChildNodeType;
        const Coord lo = box.min() >> Child::TOTAL, hi = box.max() >> Child::TOTAL;
        const double slots = double(hi.x() - lo.x() + 1) * double(hi.y() - lo.y() + 1) *
                             double(hi.z() - lo.z() + 1);
        if (slots < double(root.getTableSize())) {
            for (int x = lo.x(); x <= hi.x(); ++x)
                for (int y = lo.y(); y <= hi.y(); ++y)
                    for (int z = lo.z(); z <= hi.z(); ++z) {
                        const int d = int(Child::DIM);
                        const Coord origin(x * d, y * d, z * d);
                        if (auto* child = root.probeConstNode<Child>(origin)) visit(*child);
                        else add_held(root.getValue(origin)); // a tile's value, or the background
                    }
            return;
        }
        uint64_t covered = 0;
        auto overlap = [&](CoordBBox b) {
            b.intersect(box);
            covered += b.volume();
        };
        for (auto it = root.cbeginChildOn(); it; ++it) {
            if (!it->getNodeBoundingBox().hasOverlap(box)) continue;
            overlap(it->getNodeBoundingBox());
            visit(*it);
        }
        for (auto it = root.cbeginValueAll(); it; ++it) {
            const CoordBBox tile = CoordBBox::createCube(it.getCoord(), Child::DIM);
            if (!tile.hasOverlap(box)) continue;
            overlap(tile);
            add_held(*it);
        }
        if (covered < box.volume()) add_held(root.background());
    }
};

} // namespace

// ---------------------------------------------------------------------------------------
struct VdbFile::Impl {
    std::string path;
    std::string version;
    // The grids read (all, or those asked for), and the names of every grid in the file.
    openvdb::GridPtrVecPtr grids;
    std::vector<std::string> names;
    openvdb::MetaMap::Ptr meta;
    // The float grids' values held by nulltrack, by tree (an instance shares its parent's).
    std::map<const openvdb::TreeBase*, std::shared_ptr<const LeafStore>> stores;

    std::shared_ptr<const LeafStore> store_of(const GridBase& g) const {
        const auto it = stores.find(&g.baseTree());
        return it == stores.end() ? nullptr : it->second;
    }
};

struct ScalarGrid::Impl {
    FloatGrid::ConstPtr grid;
    // Its leaf values, if nulltrack holds them (then its leaves have no buffers).
    std::shared_ptr<const LeafStore> store;
    std::string where;
};

// OpenVDB's own trilinear sampler through an accessor: the baseline of `bench lookups` and
// the reference the flat tree's lookups are tested against.
struct BoxSampler::Impl {
    FloatGrid::ConstPtr grid;
    FloatGrid::ConstAccessor acc;
    openvdb::tools::GridSampler<FloatGrid::ConstAccessor, openvdb::tools::BoxSampler> box;

    explicit Impl(FloatGrid::ConstPtr g)
        : grid(g), acc(g->getConstAccessor()), box(acc, g->transform()) {}
};

struct VdbWriter::Impl {
    openvdb::GridPtrVec grids;
    openvdb::MetaMap meta;
};

// ---------------------------------------------------------------------------------------
VdbFile::VdbFile(std::unique_ptr<Impl> i) : impl(std::move(i)) {}
VdbFile::~VdbFile() = default;
ScalarGrid::ScalarGrid(std::unique_ptr<Impl> i) : impl(std::move(i)) {}
ScalarGrid::~ScalarGrid() = default;
BoxSampler::BoxSampler(std::unique_ptr<Impl> i) : impl(std::move(i)) {}
BoxSampler::~BoxSampler() = default;
VdbWriter::VdbWriter(std::unique_ptr<Impl> i) : impl(std::move(i)) {}
VdbWriter::~VdbWriter() = default;

void initialize() { openvdb::initialize(); }

namespace {

// One leaf's record in a grid's data section: the leaf, and where its value mask starts.
template <typename LeafT> struct LeafRecord {
    LeafT* leaf;
    std::streamoff at;
};

// How a grid's leaf records are laid out: the file's format version and the grid's
// compression flags, half storage and value size, and where its data section ends.
struct Layout {
    VersionId library;
    uint32_t file_version;
    uint32_t compression;
    bool half;
    std::streamoff end;
};

// A file read forwards through a large buffer, skipping without a system call where the
// skip lands in the buffer (an ifstream's seek discards its buffer: a call per leaf).
class Window {
public:
    Window(int fd, std::streamoff at) : fd_(fd), start_(at), buf_(1 << 20) {}
    std::streamoff pos() const { return start_ + std::streamoff(next_); }
    void skip(std::streamoff n) {
        if (std::streamoff(next_) + n <= std::streamoff(have_)) {
            next_ += size_t(n);
        } else {
            start_ = pos() + n;
            next_ = have_ = 0;
        }
    }
    void read(void* out, size_t n) {
        if (next_ + n > have_) fill();
        if (next_ + n > have_)
            throw std::ios_base::failure("file ends early");
        std::memcpy(out, buf_.data() + next_, n);
        next_ += n;
    }

private:
    void fill() {
        start_ = pos();
        next_ = 0;
        const ssize_t got = ::pread(fd_, buf_.data(), buf_.size(), start_);
        have_ = got > 0 ? size_t(got) : 0;
    }
    int fd_;
    std::streamoff start_;
    size_t next_ = 0, have_ = 0;
    std::vector<char> buf_;
};

// Walks a grid's data section, leaf by leaf in the order OpenVDB wrote them (its leaf
// iterator's), reading only each record's headers — the value mask, the mask-compression
// flag, the inactive values' and selection mask's sizes, a compressed chunk's stored size —
// and skipping the values. A record that could not have been written (a mask unlike the
// topology's, an uncompressed chunk of another size than its values, a chunk running past
// the grid's end) is refused: those are what make OpenVDB's own reader copy past its
// buffers. Mirrors io::readCompressedValues (OpenVDB 10) for file versions with node-mask
// compression.
template <typename GridT>
std::vector<LeafRecord<typename GridT::TreeType::LeafNodeType>> walk(GridT& grid, Window& w,
                                                                     const Layout& l) {
    using LeafT = typename GridT::TreeType::LeafNodeType;
    using ValueT = typename GridT::ValueType;
    using io::RealToHalf;
    constexpr bool real = RealToHalf<ValueT>::isReal;
    const int64_t value_bytes =
        (l.half && real) ? sizeof(typename RealToHalf<ValueT>::HalfT) : sizeof(ValueT);
    const bool mask_compressed = l.compression & io::COMPRESS_ACTIVE_MASK;
    const bool chunked = l.compression & (io::COMPRESS_BLOSC | io::COMPRESS_ZIP);
    std::vector<LeafRecord<LeafT>> out;
    out.reserve(grid.tree().leafCount());
    for (auto it = grid.tree().beginLeaf(); it; ++it) {
        const std::streamoff at = w.pos();
        auto refuse = [&](const std::string& what) {
            const Coord o = it->origin();
            throw Refusal("corrupt VDB file: grid '" + grid.getName() + "', leaf at (" +
                          std::to_string(o.x()) + ", " + std::to_string(o.y()) + ", " +
                          std::to_string(o.z()) + "): " + what);
        };
        typename LeafT::NodeMaskType mask;
        static_assert(sizeof(mask) == LeafT::NodeMaskType::WORD_COUNT * 8);
        w.read(&mask, sizeof(mask));
        if (mask != it->getValueMask())
            refuse("its value mask in the data differs from the one in the topology");
        int8_t meta = 0;
        w.read(&meta, 1);
        if (meta == io::NO_MASK_AND_ONE_INACTIVE_VAL || meta == io::MASK_AND_ONE_INACTIVE_VAL)
            w.skip(sizeof(ValueT));
        if (meta == io::MASK_AND_TWO_INACTIVE_VALS) w.skip(2 * sizeof(ValueT));
        if (meta == io::MASK_AND_NO_INACTIVE_VALS || meta == io::MASK_AND_ONE_INACTIVE_VAL ||
            meta == io::MASK_AND_TWO_INACTIVE_VALS)
            w.skip(sizeof(mask));
        const int64_t count = (mask_compressed && meta != io::NO_MASK_AND_ALL_VALS)
                                  ? int64_t(mask.countOn())
                                  : int64_t(LeafT::SIZE);
        const int64_t bytes = count * value_bytes;
        // A half reader reads nothing for no values; every other reader reads a chunk.
        if (!(l.half && real && count < 1)) {
            if (chunked) {
                int64_t stored = 0;
                w.read(&stored, 8);
                // (stored against -bytes: negating a damaged stored size could overflow)
                if (stored <= 0 && stored != -bytes)
                    refuse("an uncompressed chunk of " + std::to_string(-stored) +
                           " bytes where its values take " + std::to_string(bytes));
                if (stored > 0 && stored > l.end - w.pos())
                    refuse("a compressed chunk of " + std::to_string(stored) +
                           " bytes runs past the grid's end");
                w.skip(stored > 0 ? stored : -stored);
            } else {
                w.skip(bytes);
            }
        }
        if (w.pos() > l.end) refuse("its values run past the grid's end");
        out.push_back({&*it, at});
    }
    return out;
}

// A read-only stream buffer over bytes in memory, seekable within them.
struct Bytes : std::streambuf {
    Bytes(char* b, size_t n) { setg(b, b, b + n); }
    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode) override {
        char* base = dir == std::ios_base::beg ? eback() : dir == std::ios_base::cur ? gptr() : egptr();
        return seekpos(pos_type(base - eback() + off), std::ios_base::in);
    }
    pos_type seekpos(pos_type p, std::ios_base::openmode) override {
        if (p < 0 || p > egptr() - eback()) return pos_type(off_type(-1));
        setg(eback(), eback() + off_type(p), egptr());
        return p;
    }
};

// Reads the leaves' values in parallel, in runs of consecutive records each read with one
// call and decoded from memory by OpenVDB's decoder: every record was walked (and its sizes
// checked) first, so the decoder reads it safely. A float grid's values go to `store` where
// one is given (each leaf's transient data set to its index there), others to the leaves.
template <typename LeafT>
void decode(int fd, const std::vector<LeafRecord<LeafT>>& records, const Layout& l,
            std::streamoff data_end, const typename LeafT::ValueType& background,
            LeafStore* store) {
    // Runs of at most 256 records (simple_partitioner): the default partitioner hands out
    // runs of an eighth of the grid, read and decoded whole, so one thread ended alone.
    tbb::parallel_for(
        tbb::blocked_range<size_t>(0, records.size(), 256),
        [&](const tbb::blocked_range<size_t>& r) {
            const std::streamoff from = records[r.begin()].at;
            const std::streamoff to =
                r.end() < records.size() ? records[r.end()].at : data_end;
            std::vector<char> bytes(size_t(to - from));
            for (size_t done = 0; done < bytes.size();) {
                const ssize_t got =
                    ::pread(fd, bytes.data() + done, bytes.size() - done, from + done);
                if (got <= 0) throw std::ios_base::failure("file ends early");
                done += size_t(got);
            }
            Bytes buf(bytes.data(), bytes.size());
            std::istream in(&buf);
            in.exceptions(std::ios::failbit | std::ios::badbit);
            auto meta = std::make_shared<io::StreamMetadata>();
            meta->setHalfFloat(l.half);
            io::setStreamMetadataPtr(in, meta, /*transfer=*/false);
            io::setVersion(in, l.library, l.file_version);
            io::setDataCompression(in, l.compression);
            io::setGridBackgroundValuePtr(in, &background);
            for (size_t i = r.begin(); i != r.end(); ++i) {
                LeafT& leaf = *records[i].leaf;
                in.seekg(records[i].at - from + std::streamoff(leaf.getValueMask().memUsage()));
                if constexpr (std::is_same_v<typename LeafT::ValueType, float>) {
                    if (store) {
                        float values[LeafT::SIZE];
                        float* out = store->kind == Precision::Full
                                         ? store->full.get() + i * LeafT::SIZE
                                         : values;
                        io::readCompressedValues(in, out, LeafT::SIZE, leaf.getValueMask(),
                                                 l.half);
                        leaf.setTransientData(openvdb::Index32(i));
                        store->put(i, out);
                        continue;
                    }
                }
                leaf.buffer().allocate();
                io::readCompressedValues(in, leaf.buffer().data(), LeafT::SIZE,
                                         leaf.getValueMask(), l.half);
            }
        },
        tbb::simple_partitioner());
}

// The grid types whose leaves are OpenVDB's generic LeafNode<T> (values in chunks): the
// walk and the parallel reader know their layout. Others (bool, mask, points) are read by
// OpenVDB, whole.
using Chunked = openvdb::TypeList<FloatGrid, openvdb::DoubleGrid, openvdb::Vec3SGrid,
                                  openvdb::Vec3DGrid, openvdb::Int32Grid, openvdb::Int64Grid,
                                  openvdb::Vec3IGrid>;

// OpenVDB's stream reader (io::Stream's loop), reading only the grids asked for: the others
// are skipped by seeking past them where the file says where they end (files written by
// io::File do), so their trees are never in memory. An instance whose parent was skipped
// has the parent read after all. A name asked for twice counts once.
struct GridReader : openvdb::io::Archive {
    ReadMode mode;
    Precision precision;
    std::string path;
    // The file-level stream metadata: the stream holds the address of this pointer.
    io::StreamMetadata::Ptr file_meta = std::make_shared<io::StreamMetadata>();

    GridReader(ReadMode m, Precision h, std::string p) : mode(m), precision(h), path(std::move(p)) {}

    void read(std::istream& is, const std::set<std::string>* wanted, VdbFile::Impl& out) {
        readHeader(is);
        openvdb::io::setStreamMetadataPtr(is, file_meta, /*transfer=*/false);
        openvdb::io::setVersion(is, libraryVersion(), fileVersion());
        openvdb::io::setDataCompression(is, compression());
        out.version = version();
        out.meta = std::make_shared<openvdb::MetaMap>();
        out.meta->readMeta(is);
        const int32_t count = readGridCount(is);
        if (count < 0) throw Refusal("corrupt VDB file: it declares a negative number of grids");
        out.grids = std::make_shared<openvdb::GridPtrVec>();
        std::vector<openvdb::io::GridDescriptor> read, skipped;
        NamedGridMap named;
        size_t found = 0;
        for (int32_t i = 0; i < count; ++i) {
            openvdb::io::GridDescriptor gd;
            gd.read(is);
            out.names.push_back(gd.gridName());
            if (wanted && !wanted->count(gd.gridName()) && gd.getEndPos() > 0) {
                gd.seekToEnd(is);
                skipped.push_back(gd);
                continue;
            }
            named[gd.uniqueName()] = load(gd, is, out);
            read.push_back(gd);
            // Once every grid asked for is in, the rest of the file is not looked at (not
            // even its descriptors: damage there is not this scene's concern).
            if (wanted && ++found == wanted->size()) break;
        }
        for (const auto& gd : read) {
            if (!gd.isInstance() || named.count(gd.instanceParentName())) continue;
            for (const auto& parent : skipped)
                if (parent.uniqueName() == gd.instanceParentName()) {
                    parent.seekToGrid(is);
                    named[parent.uniqueName()] = load(parent, is, out);
                }
        }
        for (const auto& gd : read) connectInstance(gd, named);
    }

    GridBase::Ptr load(const openvdb::io::GridDescriptor& gd, std::istream& is,
                       VdbFile::Impl& out) {
        if (!GridBase::isRegistered(gd.gridType()))
            throw std::runtime_error("grid '" + gd.gridName() + "' has type " + gd.gridType() +
                                     ", which this OpenVDB does not know");
        GridBase::Ptr grid = GridBase::createGrid(gd.gridType());
        grid->setSaveFloatAsHalf(gd.saveFloatAsHalf());
        if (mode == ReadMode::OpenVdb) readGrid(grid, gd, is);
        else read_own(grid, gd, is, out);
        out.grids->push_back(grid);
        return grid;
    }

    // Archive::readGrid's steps (OpenVDB 10), with the data section read by `walk` (and,
    // unless only checking, `decode`) where the grid's type and the file's version allow.
    void read_own(const GridBase::Ptr& grid, const openvdb::io::GridDescriptor& gd,
                  std::istream& is, VdbFile::Impl& out) {
        // The grid's metadata for its read, the file's again after it (on errors too).
        struct Restore {
            std::istream& is;
            io::StreamMetadata::Ptr& file;
            ~Restore() { io::setStreamMetadataPtr(is, file, /*transfer=*/false); }
        } restore{is, file_meta};
        readGridCompression(is);
        auto meta = std::make_shared<io::StreamMetadata>(*file_meta);
        meta->setHalfFloat(grid->saveFloatAsHalf());
        io::setStreamMetadataPtr(is, meta, /*transfer=*/false);
        io::setGridClass(is, openvdb::GRID_UNKNOWN);
        io::setGridBackgroundValuePtr(is, nullptr);
        grid->readMeta(is);
        meta->gridMetadata() = static_cast<openvdb::MetaMap&>(*grid);
        io::setGridClass(is, grid->getGridClass());
        const uint32_t version = io::getFormatVersion(is);
        if (version >= openvdb::OPENVDB_FILE_VERSION_GRID_INSTANCING) {
            grid->readTransform(is);
            if (!gd.isInstance()) {
                grid->readTopology(is);
                read_data(*grid, gd, is, out);
            }
        } else {
            grid->readTopology(is);
            grid->readTransform(is);
            read_data(*grid, gd, is, out);
        }
        if (version < openvdb::OPENVDB_FILE_VERSION_NO_GRIDMAP && grid->getName().empty())
            grid->setName(gd.gridName());
    }

    void read_data(GridBase& grid, const openvdb::io::GridDescriptor& gd, std::istream& is,
                   VdbFile::Impl& out) const {
        const Layout l{libraryVersion(), io::getFormatVersion(is), io::getDataCompression(is),
                       grid.saveFloatAsHalf(),
                       gd.getEndPos() > 0 ? std::streamoff(gd.getEndPos())
                                          : std::numeric_limits<std::streamoff>::max()};
        struct Fd {
            int fd;
            ~Fd() { if (fd >= 0) ::close(fd); }
        } file{-1};
        const bool own =
            l.file_version >= openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION &&
            grid.apply<Chunked>([&](auto& g) {
                file.fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
                if (file.fd < 0) throw Refusal("cannot open file");
                Window w(file.fd, is.tellg());
                const auto records = walk(g, w, l);
                if (l.end != std::numeric_limits<std::streamoff>::max() && w.pos() != l.end)
                    throw Refusal("corrupt VDB file: grid '" + g.getName() +
                                  "': its leaves' data ends at byte " +
                                  std::to_string(w.pos()) + ", its descriptor says " +
                                  std::to_string(l.end));
                if (mode != ReadMode::Parallel) {
                } else if constexpr (std::is_same_v<std::decay_t<decltype(g)>, FloatGrid>) {
                    out.stores[&g.baseTree()] = held(g, records, l, file.fd, w.pos());
                } else {
                    decode(file.fd, records, l, w.pos(), g.tree().background(), nullptr);
                }
                is.seekg(w.pos());
            });
        // Other types and old files: OpenVDB's own reader (in the checking child first).
        if (!own) grid.readBuffers(is);
    }

    // A float grid's values decoded into a store at the precision asked for: fp8 where
    // every value is finite (`Fp8IfFits`), else half where it holds them (`HalfIfFits`: no
    // finite value beyond half's range, and the largest not below its smallest normal,
    // 2^-14, so that every value is within 2^-11 of the largest), else full; `Half` refuses
    // a grid half cannot hold, `Fp8` one with a NaN or an infinity.
    std::shared_ptr<LeafStore> held(const FloatGrid& g,
                                    const std::vector<LeafRecord<FloatGrid::TreeType::LeafNodeType>>& records,
                                    const Layout& l, int fd, std::streamoff end) const {
        auto store = std::make_shared<LeafStore>();
        Precision kind = precision == Precision::HalfIfFits  ? Precision::Half
                         : precision == Precision::Fp8IfFits ? Precision::Fp8
                                                             : precision;
        store->allocate(records.size(), kind);
        decode(fd, records, l, end, g.tree().background(), store.get());
        if (precision == Precision::Fp8 && store->nonfinite)
            throw Refusal("grid '" + g.getName() +
                          "' holds NaN or infinite values, which 8-bit (fp8) leaves cannot: "
                          "render it with render.precision = \"half\" or \"full\"");
        if (precision == Precision::Fp8IfFits && store->nonfinite) {
            kind = Precision::Half;
            store->allocate(records.size(), kind);
            decode(fd, records, l, end, g.tree().background(), store.get());
        }
        if (kind != Precision::Half) return store;
        float largest = 0;
        for (size_t i = 0; i < records.size(); ++i)
            if (store->ranges[i].lo <= store->ranges[i].hi)  // a leaf with a finite value
                largest = std::max({largest, std::abs(store->ranges[i].lo),
                                    std::abs(store->ranges[i].hi)});
        bool over = store->overflow;
        auto add = [&](float v) {
            const float h = store->held(v);
            over |= std::isfinite(v) && !std::isfinite(h);
            if (std::isfinite(h)) largest = std::max(largest, std::abs(h));
        };
        add(g.background());
        auto tile = g.tree().cbeginValueAll();
        tile.setMaxDepth(tile.getLeafDepth() - 1);
        for (; tile; ++tile) add(*tile);
        if (precision == Precision::Half && over)
            throw Refusal("grid '" + g.getName() +
                          "' holds values beyond half precision's range (65504): render it "
                          "with render.precision = \"full\"");
        const bool fits = !over && (largest == 0 || largest >= 0x1p-14f);
        if (precision != Precision::Half && !fits) {
            store->allocate(records.size(), Precision::Full);
            decode(fd, records, l, end, g.tree().background(), store.get());
        }
        return store;
    }

    openvdb::io::Archive::Ptr copy() const override {
        return std::make_shared<GridReader>(*this);
    }
};

} // namespace

std::unique_ptr<VdbFile> open_vdb(rust::Str path_str, rust::Slice<const rust::String> only,
                                  bool all, ReadMode mode, Precision precision) {
    const std::string path = str(path_str);
    const char* too_big =
        ": corrupt VDB file: it declares more data than memory holds (a damaged count or size)";
    try {
        // Read through a stream that throws on a short read, so a truncated file is an
        // error rather than a file with fewer grids.
        std::ifstream in(path, std::ios::binary);
        if (!in) throw Refusal("cannot open file");
        char magic[8] = {};
        in.read(magic, 8);
        if (in.gcount() != 8 || std::memcmp(magic, "\x20\x42\x44\x56\0\0\0\0", 8) != 0)
            throw Refusal("not a VDB file (it does not start with OpenVDB's magic number)");
        in.seekg(0);
        in.exceptions(std::ios::failbit | std::ios::badbit);
        std::set<std::string> wanted;
        for (const auto& name : only) wanted.insert(std::string(name));
        auto impl = std::make_unique<VdbFile::Impl>();
        impl->path = path;
        GridReader(mode, precision, path).read(in, all ? nullptr : &wanted, *impl);
        return std::make_unique<VdbFile>(std::move(impl));
    } catch (const Refusal& e) {
        fail(path, e);
    } catch (const std::ios_base::failure&) {
        throw std::runtime_error(path + ": file ends early (truncated or not a complete VDB file)");
    } catch (const std::bad_alloc&) {
        throw std::runtime_error(path + too_big);
    } catch (const std::length_error&) {
        throw std::runtime_error(path + too_big);
    } catch (const std::exception& e) {
        // OpenVDB's own words (e.g. a grid type or map name read from damaged bytes) say what
        // failed; the frame says that the file, not the renderer, is at fault.
        throw std::runtime_error(path + ": corrupt or unreadable VDB file (OpenVDB: " +
                                 e.what() + ")");
    }
}

rust::Vec<rust::String> VdbFile::resident_grids() const {
    rust::Vec<rust::String> out;
    for (const auto& g : *impl->grids)
        if (g) out.push_back(text(g->getName()));
    return out;
}

FileInfo VdbFile::info(bool ranges) const {
    try {
        FileInfo f;
        f.path = text(impl->path);
        f.version = text(impl->version);
        if (impl->meta) f.metadata = metadata_of(*impl->meta);
        for (const auto& g : *impl->grids)
            if (g) f.grids.push_back(info_of(*g, ranges, impl->store_of(*g).get()));
        return f;
    } catch (const std::exception& e) {
        fail(impl->path, e);
    }
}

namespace {

// One channel of a vec3 grid as a float grid of the same topology (tiles included).
template <typename VecGrid>
FloatGrid::Ptr component_of(const VecGrid& v, int c) {
    auto tree = std::make_shared<FloatGrid::TreeType>(v.tree(), float(v.background()[c]),
                                                      openvdb::TopologyCopy());
    auto acc = v.getConstAccessor();
    for (auto it = tree->beginValueOn(); it; ++it) it.setValue(float(acc.getValue(it.getCoord())[c]));
    auto out = FloatGrid::create(tree);
    out->setTransform(v.transform().copy());
    out->setName(v.getName());
    out->setGridClass(openvdb::GRID_FOG_VOLUME);
    return out;
}

// The grid of that name, or an error naming the file's grids.
GridBase::ConstPtr find_grid(const VdbFile::Impl& file, const std::string& name) {
    GridBase::ConstPtr found;
    for (const auto& g : *file.grids)
        if (g && g->getName() == name && !found) found = g;
    if (!found) {
        std::vector<std::string> names = file.names;
        std::sort(names.begin(), names.end());
        std::string list;
        for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
        throw std::runtime_error(file.path + ": no grid named '" + name +
                                 "'; the file has: " + (list.empty() ? "no grids" : list));
    }
    return found;
}

}  // namespace

std::unique_ptr<ScalarGrid> VdbFile::scalar_grid(rust::Str name_str) const {
    const std::string name = str(name_str);
    const std::string where = impl->path + ", grid '" + name + "'";
    const GridBase::ConstPtr found = find_grid(*impl, name);
    if (found->getGridClass() == openvdb::GRID_LEVEL_SET)
        throw std::runtime_error(
            where + " is a level set (signed distance), not a density; convert it to a fog "
                    "volume first (e.g. openvdb::tools::sdfToFogVolume or Houdini's Convert VDB)");
    auto impl_out = std::make_unique<ScalarGrid::Impl>();
    impl_out->where = where;
    try {
        if (auto f = openvdb::GridBase::constGrid<FloatGrid>(found)) {
            impl_out->grid = f;
            impl_out->store = impl->store_of(*f);
        } else if (auto d = openvdb::GridBase::constGrid<openvdb::DoubleGrid>(found)) {
            // Densities are sampled in single precision: convert once, keeping sparsity.
            auto converted = FloatGrid::create(std::make_shared<FloatGrid::TreeType>(d->tree()));
            converted->setTransform(d->transform().copy());
            converted->setName(d->getName());
            converted->setGridClass(d->getGridClass());
            impl_out->grid = converted;
        } else if (found->isType<openvdb::Vec3SGrid>() || found->isType<openvdb::Vec3DGrid>()) {
            throw std::runtime_error(
                "is a vec3 grid (" + found->valueType() +
                "); read one of its channels with the vdb node's key component = \"r\", \"g\" "
                "or \"b\" (or \"x\", \"y\", \"z\")");
        } else {
            throw std::runtime_error("has value type " + found->valueType() +
                                     "; a density must be a float or double grid");
        }
    } catch (const std::exception& e) {
        fail(where, e);
    }
    return std::make_unique<ScalarGrid>(std::move(impl_out));
}

std::unique_ptr<ScalarGrid> VdbFile::component_grid(rust::Str name_str, uint8_t component) const {
    const std::string name = str(name_str);
    const std::string where = impl->path + ", grid '" + name + "'";
    const GridBase::ConstPtr found = find_grid(*impl, name);
    auto impl_out = std::make_unique<ScalarGrid::Impl>();
    impl_out->where = where + " channel " + std::to_string(int(component));
    try {
        if (component > 2) throw std::runtime_error("a vec3 grid has channels 0, 1 and 2");
        if (auto v = openvdb::GridBase::constGrid<openvdb::Vec3SGrid>(found)) {
            impl_out->grid = component_of(*v, component);
        } else if (auto d = openvdb::GridBase::constGrid<openvdb::Vec3DGrid>(found)) {
            impl_out->grid = component_of(*d, component);
        } else {
            throw std::runtime_error("has value type " + found->valueType() +
                                     "; the key component reads a channel of a vec3 grid "
                                     "(remove it to read a float grid)");
        }
    } catch (const std::exception& e) {
        fail(where, e);
    }
    return std::make_unique<ScalarGrid>(std::move(impl_out));
}

std::unique_ptr<BoxSampler> ScalarGrid::box_sampler() const {
    const LeafStore* store = impl->store.get();
    if (!store) return std::make_unique<BoxSampler>(std::make_unique<BoxSampler::Impl>(impl->grid));
    try {
        // OpenVDB's sampler reads leaf buffers: a copy of the grid with its values as held.
        const FloatGrid::Ptr copy = impl->grid->deepCopy();
        for (auto leaf = copy->tree().beginLeaf(); leaf; ++leaf) {
            leaf->buffer().allocate();
            float* d = leaf->buffer().data();
            for (int n = 0; n < 512; ++n) d[n] = store->at(leaf->transientData(), n);
        }
        auto tile = copy->tree().beginValueAll();
        tile.setMaxDepth(tile.getLeafDepth() - 1);
        for (; tile; ++tile) tile.setValue(store->held(*tile));
        copy->tree().root().setBackground(store->held(copy->background()), false);
        return std::make_unique<BoxSampler>(std::make_unique<BoxSampler::Impl>(copy));
    } catch (const std::exception& e) {
        fail(impl->where, e);
    }
}

TreeInventory ScalarGrid::inventory() const {
    const FloatGrid& g = *impl->grid;
    const LeafStore* store = impl->store.get();
    const float bg = g.background();
    const bool half = store && store->kind == Precision::Half;
    auto bits = [&](float v) -> uint16_t { return half ? openvdb::math::half(v).bits() : 0; };
    TreeInventory out;
    out.held = store ? store->kind : Precision::Full;
    out.background = store ? store->held(bg) : bg;
    out.background_bits = bits(bg);
    const auto& xf = g.transform();
    out.linear = xf.isLinear();
    if (out.linear) {
        // OpenVDB matrices act on row vectors: index = [x y z 1] * inverse.
        const auto inv = xf.baseMap()->getAffineMap()->getMat4().inverse();
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 4; ++c) out.world_to_index.push_back(inv(c, r));
    }
    auto tile = [&](const Coord& c, int edge, float v) {
        // NaN compares unequal, so a NaN tile is kept (and reads NaN, as OpenVDB's does).
        if (v != bg)
            out.tiles.push_back(
                TileRef{Coord3{c.x(), c.y(), c.z()}, edge, store ? store->held(v) : v, bits(v)});
    };
    using Root = FloatGrid::TreeType::RootNodeType;
    using Upper = Root::ChildNodeType;
    using Lower = Upper::ChildNodeType;
    const Root& root = g.tree().root();
    for (auto t = root.cbeginValueAll(); t; ++t) tile(t.getCoord(), Upper::DIM, *t);
    for (auto u = root.cbeginChildOn(); u; ++u) {
        for (auto t = u->cbeginValueAll(); t; ++t) tile(t.getCoord(), Lower::DIM, *t);
        for (auto l = u->cbeginChildOn(); l; ++l) {
            for (auto t = l->cbeginValueAll(); t; ++t)
                tile(t.getCoord(), Lower::ChildNodeType::DIM, *t);
            for (auto leaf = l->cbeginChildOn(); leaf; ++leaf) {
                const Coord o = leaf->origin();
                const void* data = store ? store->data(leaf->transientData())
                                         : static_cast<const void*>(leaf->buffer().data());
                out.leaves.push_back(
                    LeafRef{Coord3{o.x(), o.y(), o.z()}, reinterpret_cast<size_t>(data)});
            }
        }
    }
    return out;
}

Vec3d ScalarGrid::world_to_index(Vec3d p) const {
    const auto q = impl->grid->transform().worldToIndex(openvdb::Vec3d(p.x, p.y, p.z));
    return Vec3d{q.x(), q.y(), q.z()};
}

ValueRange ScalarGrid::range_over_box(Vec3d wmin, Vec3d wmax) const {
    try {
        const auto& xf = impl->grid->transform();
        // Index-space bounds of the box's 8 corners, then the trilinear stencil's voxels.
        openvdb::Vec3d lo(std::numeric_limits<double>::infinity());
        openvdb::Vec3d hi(-std::numeric_limits<double>::infinity());
        for (int n = 0; n < 8; ++n) {
            const openvdb::Vec3d c((n & 4) ? wmax.x : wmin.x, (n & 2) ? wmax.y : wmin.y,
                                   (n & 1) ? wmax.z : wmin.z);
            const openvdb::Vec3d p = xf.worldToIndex(c);
            lo = openvdb::math::minComponent(lo, p);
            hi = openvdb::math::maxComponent(hi, p);
        }
        constexpr double limit = 1.0e9;
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::max(lo[a], -limit);
            hi[a] = std::min(hi[a], limit);
        }
        RangeOverBox r;
        r.store = impl->store.get();
        r.box = CoordBBox(Coord::floor(lo), Coord::floor(hi).offsetBy(1));
        r.visit_root(impl->grid->tree().root());
        return ValueRange{r.lo, r.hi};
    } catch (const std::exception& e) {
        fail(impl->where, e);
    }
}

float BoxSampler::sample(float x, float y, float z) {
    return impl->box.wsSample(openvdb::Vec3d(x, y, z));
}

std::unique_ptr<VdbWriter> new_vdb_writer() {
    return std::make_unique<VdbWriter>(std::make_unique<VdbWriter::Impl>());
}

void VdbWriter::add_grid(rust::Str name, rust::Slice<const double> m, rust::Str storage_str) {
    try {
        if (m.size() != 16) throw std::runtime_error("a transform needs 16 values");
        openvdb::Mat4d mat;
        for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) mat(r, c) = m.data()[r * 4 + c];
        const std::string storage = str(storage_str);
        GridBase::Ptr grid;
        if (storage == "double") {
            grid = openvdb::DoubleGrid::create(0.0);
        } else if (storage == "float" || storage == "half") {
            grid = FloatGrid::create(0.0f);
            grid->setSaveFloatAsHalf(storage == "half");
        } else {
            throw std::runtime_error("storage '" + storage + "' is not float, half or double");
        }
        grid->setName(str(name));
        grid->setGridClass(openvdb::GRID_FOG_VOLUME);
        grid->setTransform(openvdb::math::Transform::createLinearTransform(mat));
        impl->grids.push_back(grid);
    } catch (const std::exception& e) {
        fail("grid '" + str(name) + "'", e);
    }
}

namespace {
// z varies fastest, as in OpenVDB's leaf buffers; zero stays inactive background.
template <typename GridT>
void fill_block(GridT& grid, const int32_t* origin, const int32_t* dims, const float* v) {
    auto acc = grid.getAccessor();
    for (int x = 0; x < dims[0]; ++x)
        for (int y = 0; y < dims[1]; ++y)
            for (int z = 0; z < dims[2]; ++z, ++v)
                if (*v != 0.0f)
                    acc.setValue(Coord(origin[0] + x, origin[1] + y, origin[2] + z),
                                 typename GridT::ValueType(*v));
}
} // namespace

void VdbWriter::set_block(rust::Slice<const int32_t> origin, rust::Slice<const int32_t> dims,
                          rust::Slice<const float> values) {
    if (impl->grids.empty()) throw std::runtime_error("set_block before add_grid");
    if (origin.size() != 3 || dims.size() != 3 || dims[0] < 0 || dims[1] < 0 || dims[2] < 0 ||
        values.size() != size_t(dims[0]) * size_t(dims[1]) * size_t(dims[2]))
        throw std::runtime_error("set_block: block shape does not match its values");
    const auto& grid = impl->grids.back();
    if (auto f = openvdb::gridPtrCast<FloatGrid>(grid))
        fill_block(*f, origin.data(), dims.data(), values.data());
    else if (auto d = openvdb::gridPtrCast<openvdb::DoubleGrid>(grid))
        fill_block(*d, origin.data(), dims.data(), values.data());
}

void VdbWriter::set_metadata(rust::Str key, rust::Str value) {
    impl->meta.insertMeta(str(key), openvdb::StringMetadata(str(value)));
}

void VdbWriter::write(rust::Str path_str) {
    const std::string path = str(path_str);
    try {
        for (auto& g : impl->grids) g->pruneGrid(0.0f);
        openvdb::io::File file{path};
        uint32_t compression = openvdb::io::COMPRESS_ACTIVE_MASK;
        if (openvdb::io::Archive::hasBloscCompression()) compression |= openvdb::io::COMPRESS_BLOSC;
        file.setCompression(compression);
        file.write(impl->grids, impl->meta);
        file.close();
    } catch (const std::exception& e) {
        fail(path, e);
    }
}

} // namespace nulltrack
