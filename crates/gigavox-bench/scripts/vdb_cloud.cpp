// A procedural cumulus cloud written as an OpenVDB fog volume (a float grid named `density`), for the
// side-by-side benchmark against OpenVDB's vdb_render (scripts/vdb_render.sh builds and runs this).
//
//   vdb_cloud N OUT.vdb
//
// The cloud is one resolution-independent function of the world position in the unit box [0,1]³, so
// N = 256 and N = 1024 are the same cloud sampled 4× finer: a union of spherical puffs (a fixed list)
// whose edges are broken up by five octaves of value noise. Density is in [0, 1]; voxels where it is 0
// stay inactive (the background), so the file stores only the ~10 % of the box the cloud fills. The
// transform is a uniform voxel of 1/N with voxel i's centre at world i/N, OpenVDB's convention.
//
// Build: g++ -std=c++17 -O2 vdb_cloud.cpp -lopenvdb -ltbb -lImath-3_1 -o vdb_cloud
// (Debian: libopenvdb-dev libtbb-dev libimath-dev libboost-dev).
#include <openvdb/openvdb.h>
#include <openvdb/io/File.h>
#include <tbb/parallel_for.h>
#include <tbb/blocked_range.h>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <string>
#include <vector>

namespace {

struct Puff {
    double x, y, z, r;
};

// Hand-placed puffs of a cumulus: a broad base, a rising tower and a few side turrets.
const Puff PUFFS[] = {
    {0.50, 0.38, 0.50, 0.17}, {0.33, 0.36, 0.46, 0.13}, {0.67, 0.37, 0.52, 0.13},
    {0.42, 0.36, 0.64, 0.12}, {0.58, 0.35, 0.36, 0.12}, {0.24, 0.34, 0.56, 0.09},
    {0.76, 0.35, 0.42, 0.09}, {0.50, 0.53, 0.48, 0.14}, {0.40, 0.50, 0.56, 0.10},
    {0.60, 0.51, 0.42, 0.11}, {0.52, 0.66, 0.50, 0.10}, {0.45, 0.62, 0.42, 0.08},
    {0.58, 0.63, 0.57, 0.08}, {0.53, 0.76, 0.49, 0.07}, {0.30, 0.45, 0.38, 0.07},
    {0.71, 0.47, 0.60, 0.07},
};
const int NPUFFS = sizeof(PUFFS) / sizeof(PUFFS[0]);
// How far noise moves the edge, in units of a puff's radius; and the density's ramp.
const double NOISE = 0.7, RAMP = 1.6;

inline uint32_t hash3(int32_t x, int32_t y, int32_t z) {
    uint32_t h = uint32_t(x) * 0x8da6b343u ^ uint32_t(y) * 0xd8163841u ^ uint32_t(z) * 0xcb1ab31fu;
    h ^= h >> 13;
    h *= 0x5bd1e995u;
    h ^= h >> 15;
    return h;
}

inline double lattice(int32_t x, int32_t y, int32_t z) { return hash3(x, y, z) * (1.0 / 4294967296.0); }

inline double fade(double t) { return t * t * (3.0 - 2.0 * t); }

// Value noise in [0, 1): trilinear between hashed lattice values with a smoothstep fade.
double value_noise(double x, double y, double z) {
    const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
    const int32_t ix = int32_t(fx), iy = int32_t(fy), iz = int32_t(fz);
    const double u = fade(x - fx), v = fade(y - fy), w = fade(z - fz);
    auto l = [&](int a, int b, int c) { return lattice(ix + a, iy + b, iz + c); };
    const double x00 = l(0, 0, 0) + u * (l(1, 0, 0) - l(0, 0, 0));
    const double x10 = l(0, 1, 0) + u * (l(1, 1, 0) - l(0, 1, 0));
    const double x01 = l(0, 0, 1) + u * (l(1, 0, 1) - l(0, 0, 1));
    const double x11 = l(0, 1, 1) + u * (l(1, 1, 1) - l(0, 1, 1));
    const double y0 = x00 + v * (x10 - x00), y1 = x01 + v * (x11 - x01);
    return y0 + w * (y1 - y0);
}

// Five octaves from 8 cycles per box, in [-1, 1] (roughly).
double fbm(double x, double y, double z) {
    double sum = 0.0, amp = 0.5, freq = 8.0, norm = 0.0;
    for (int o = 0; o < 5; ++o) {
        sum += amp * value_noise(x * freq + 17.3 * o, y * freq, z * freq);
        norm += amp;
        amp *= 0.5;
        freq *= 2.03;
    }
    return 2.0 * sum / norm - 1.0;
}

// max over the puffs of 1 - distance/radius: > 0 inside a puff.
double envelope(double x, double y, double z) {
    double e = -1e9;
    for (const Puff& p : PUFFS) {
        const double d = std::sqrt((x - p.x) * (x - p.x) + (y - p.y) * (y - p.y) + (z - p.z) * (z - p.z));
        e = std::max(e, 1.0 - d / p.r);
    }
    return e;
}

double density(double x, double y, double z) {
    const double e = envelope(x, y, z);
    if (e <= -NOISE) return 0.0;
    // A flatter bottom: the lowest part of the base thins out.
    const double base = std::clamp((y - 0.22) / 0.08, 0.0, 1.0);
    const double d = RAMP * (e + NOISE * fbm(x, y, z)) * base;
    return std::clamp(d, 0.0, 1.0);
}

// Whether a cube of centre c and half-edge h (world units) may hold any density.
bool may_hold(double cx, double cy, double cz, double h) {
    const double reach = h * std::sqrt(3.0);
    for (const Puff& p : PUFFS) {
        const double d = std::sqrt((cx - p.x) * (cx - p.x) + (cy - p.y) * (cy - p.y) + (cz - p.z) * (cz - p.z));
        if (1.0 - (d - reach) / p.r > -NOISE) return true;
    }
    return false;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 3) {
        std::fprintf(stderr, "usage: vdb_cloud N OUT.vdb\n");
        return 2;
    }
    const int n = std::atoi(argv[1]);
    if (n < 8 || n > 8192) {
        std::fprintf(stderr, "vdb_cloud: N must be in 8..8192\n");
        return 2;
    }
    openvdb::initialize();
    const double voxel = 1.0 / n;
    // Blocks of 8³ voxels (one leaf node each), filled in parallel into per-thread grids.
    const int blocks = (n + 7) / 8;
    std::mutex merge;
    auto grid = openvdb::FloatGrid::create(0.0f);
    tbb::parallel_for(tbb::blocked_range<int>(0, blocks), [&](const tbb::blocked_range<int>& r) {
        auto part = openvdb::FloatGrid::create(0.0f);
        auto acc = part->getAccessor();
        for (int bz = r.begin(); bz < r.end(); ++bz)
            for (int by = 0; by < blocks; ++by)
                for (int bx = 0; bx < blocks; ++bx) {
                    const double h = 4.0 * voxel;
                    if (!may_hold((bx * 8 + 3.5) * voxel, (by * 8 + 3.5) * voxel, (bz * 8 + 3.5) * voxel, h))
                        continue;
                    for (int z = bz * 8; z < std::min(n, bz * 8 + 8); ++z)
                        for (int y = by * 8; y < std::min(n, by * 8 + 8); ++y)
                            for (int x = bx * 8; x < std::min(n, bx * 8 + 8); ++x) {
                                const double d = density(x * voxel, y * voxel, z * voxel);
                                if (d > 0.0) acc.setValue(openvdb::Coord(x, y, z), float(d));
                            }
                }
        std::lock_guard<std::mutex> lock(merge);
        grid->tree().merge(part->tree());
    });
    grid->setName("density");
    grid->setGridClass(openvdb::GRID_FOG_VOLUME);
    grid->setTransform(openvdb::math::Transform::createLinearTransform(voxel));
    const auto bbox = grid->evalActiveVoxelBoundingBox();
    std::printf("vdb_cloud: %d³, %zu active voxels (%.1f %% of the box), bbox %s\n", n,
                size_t(grid->activeVoxelCount()), 100.0 * grid->activeVoxelCount() / (double(n) * n * n),
                (std::to_string(bbox.min()[0]) + "," + std::to_string(bbox.min()[1]) + "," +
                 std::to_string(bbox.min()[2]) + " .. " + std::to_string(bbox.max()[0]) + "," +
                 std::to_string(bbox.max()[1]) + "," + std::to_string(bbox.max()[2]))
                    .c_str());
    const std::string out = argv[2], tmp = out + ".tmp";
    openvdb::io::File file(tmp);
    file.write({grid});
    file.close();
    if (std::rename(tmp.c_str(), out.c_str()) != 0) {
        std::perror("vdb_cloud: rename");
        return 1;
    }
    return 0;
}
