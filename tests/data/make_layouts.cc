// Writes tests/data/layouts_{blosc,zip,none}.vdb: one file per compression, each holding
// grids whose leaves take every record layout OpenVDB's writer produces (inactive values
// equal to the background, its negative, one other value, a mask between two values, many
// values; leaves all active, and leaves with no active voxel), stored as float, half,
// double and vec3s: what nulltrack's reader must read as OpenVDB's does. The output is
// committed, so tests do not need this. Build and run from the repository's top:
//   g++ -std=c++17 -O1 tests/data/make_layouts.cc -o /tmp/make_layouts \
//       -lopenvdb -ltbb -lImath-3_1 && /tmp/make_layouts tests/data
#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <string>

using namespace openvdb;

// Leaf n (origin 8n along x) takes the n-th layout; values are exact in half.
template <typename GridT, typename Make> typename GridT::Ptr layouts(Make v, float bg) {
    auto grid = GridT::create(v(bg));
    auto acc = grid->getAccessor();
    for (int n = 0; n < 7; ++n)
        for (int i = 0; i < 8; ++i)
            for (int j = 0; j < 8; ++j)
                for (int k = 0; k < 8; ++k) {
                    const Coord c(8 * n + i, j, k);
                    const bool on = n == 5 || (n != 6 && (i + j + k) % 3 != 0);
                    const float a = 0.25f * float(i + 2 * j) + 0.125f * float(k);
                    float off = bg;                                    // 0: the background
                    if (n == 1) off = -bg;                             // 1: its negative
                    if (n == 2) off = 0.5f;                            // 2: one other value
                    if (n == 3) off = (i % 2) ? bg : 0.5f;             // 4: a mask, bg or one
                    if (n == 4) off = (i % 2) ? 0.75f : 0.5f;          // 5: two other values
                    if (n == 6) off = 0.0625f * float(i + j);          // 6: many (no active)
                    if (on) acc.setValueOn(c, v(1.0f + a));
                    else acc.setValueOff(c, v(off));
                }
    return grid;
}

int main(int argc, char** argv) {
    initialize();
    const std::string dir = argc > 1 ? argv[1] : ".";
    const struct { const char* name; uint32_t flags; } kinds[] = {
        {"blosc", io::COMPRESS_BLOSC | io::COMPRESS_ACTIVE_MASK},
        {"zip", io::COMPRESS_ZIP | io::COMPRESS_ACTIVE_MASK},
        {"none", io::COMPRESS_NONE},
    };
    for (const auto& kind : kinds) {
        GridPtrVec grids;
        auto f = layouts<FloatGrid>([](float x) { return x; }, 2.0f);
        f->setName("float");
        auto h = layouts<FloatGrid>([](float x) { return x; }, 2.0f);
        h->setName("half");
        h->setSaveFloatAsHalf(true);
        auto d = layouts<DoubleGrid>([](float x) { return double(x); }, 2.0f);
        d->setName("double");
        auto v = layouts<Vec3SGrid>([](float x) { return Vec3s(x, 2 * x, -x); }, 2.0f);
        v->setName("vec3");
        grids = {f, h, d, v};
        io::File file(dir + "/layouts_" + kind.name + ".vdb");
        file.setCompression(kind.flags);
        file.write(grids);
        file.close();
    }
    return 0;
}
