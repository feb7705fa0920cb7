#!/usr/bin/python3
"""Writes tests/data/pyopenvdb_fixtures.vdb with Debian's pyopenvdb (python3-openvdb), an
independent writer: the grid kinds a density reader must accept or refuse by name.
Run with Debian's own /usr/bin/python3; the output is committed, so tests do not need it."""
import math
import pyopenvdb as vdb

grids = []

# A level set (signed distance): refused as a density with a hint to convert it.
sphere = vdb.createLevelSetSphere(radius=1.0, center=(0, 0, 0), voxelSize=0.1, halfWidth=3)
sphere.name = "sphere_sdf"
grids.append(sphere)

# Non-scalar grids: refused as densities.
mask = vdb.BoolGrid()
mask.name = "mask"
mask.fill((0, 0, 0), (7, 7, 7), True)
grids.append(mask)
vel = vdb.Vec3SGrid()
vel.name = "vel"
vel.fill((0, 0, 0), (7, 7, 7), (1, 0, 0))
grids.append(vel)

# A float fog volume stored as half, under a rotated, scaled, translated transform, holding
# a linear field of the index coordinates: v = 1 + 0.25 i + 0.5 j + 0.125 k (exact in half).
lin = vdb.FloatGrid()
lin.name = "linear_half"
lin.gridClass = vdb.GridClass.FOG_VOLUME
acc = lin.getAccessor()
for i in range(0, 12):
    for j in range(0, 12):
        for k in range(0, 12):
            acc.setValueOn((i, j, k), 1.0 + 0.25 * i + 0.5 * j + 0.125 * k)
lin.saveFloatAsHalf = True
c, s = math.cos(0.5), math.sin(0.5)
h = 0.2
lin.transform = vdb.createLinearTransform(
    [[h * c, h * s, 0, 0], [-h * s, h * c, 0, 0], [0, 0, h, 0], [0.3, -0.7, 1.1, 1]]
)
grids.append(lin)

# A fog volume with values a renderer must not propagate: NaN, inf and negative voxels in
# a block of 0.5.
bad = vdb.FloatGrid()
bad.name = "bad_values"
bad.gridClass = vdb.GridClass.FOG_VOLUME
bad.fill((0, 0, 0), (15, 15, 15), 0.5)
acc = bad.getAccessor()
acc.setValueOn((3, 3, 3), float("nan"))
acc.setValueOn((8, 8, 8), float("inf"))
acc.setValueOn((5, 9, 5), -2.0)
bad.transform = vdb.createLinearTransform(voxelSize=0.1)
grids.append(bad)

vdb.write("pyopenvdb_fixtures.vdb", grids=grids, metadata={"creator": "make_fixtures.py"})

# Tiles that declare far more voxels than the file stores: a renderer's work must follow the
# stored data. A 16384^3 active tile region of 0.5 (4.4e12 voxels in a file of under 2 KB),
# and a 4096^3 region of NaN tiles (6.9e10 voxels) holding a 64^3 block of 0.5.
huge = vdb.FloatGrid()
huge.name = "huge_tile"
huge.gridClass = vdb.GridClass.FOG_VOLUME
huge.fill((0, 0, 0), (16383, 16383, 16383), 0.5)
huge.transform = vdb.createLinearTransform(voxelSize=0.001)
nan = vdb.FloatGrid()
nan.name = "nan_tile"
nan.gridClass = vdb.GridClass.FOG_VOLUME
nan.fill((0, 0, 0), (4095, 4095, 4095), float("nan"))
nan.fill((0, 0, 0), (63, 63, 63), 0.5)
nan.transform = vdb.createLinearTransform(voxelSize=0.01)
vdb.write("tiles.vdb", grids=[huge, nan], metadata={"creator": "make_fixtures.py"})

# Every kind of node the flat tree indexes: leaves of varied values, a leaf-sized tile (8^3),
# a lower-node tile (128^3), a root tile (4096^3), negative coordinates, and a grid under a
# frustum (non-affine) transform.
import random
rng = random.Random(5)
tree = vdb.FloatGrid()
tree.name = "tree"
tree.gridClass = vdb.GridClass.FOG_VOLUME
tree.transform = vdb.createLinearTransform(voxelSize=0.05)
tree.fill((0, 0, 0), (127, 127, 127), 1.0)
tree.fill((128, 0, 0), (135, 7, 7), 2.0)
tree.fill((-8, -8, -8), (-1, -1, -1), 3.0)
tree.fill((-4096, 0, 0), (-1, 4095, 4095), 0.25)
acc = tree.getAccessor()
for _ in range(3000):
    ijk = (rng.randint(128, 160), rng.randint(-20, 20), rng.randint(-4, 30))
    acc.setValueOn(ijk, rng.uniform(0.0, 4.0))
frustum = vdb.FloatGrid()
frustum.name = "frustum"
frustum.gridClass = vdb.GridClass.FOG_VOLUME
frustum.transform = vdb.createFrustumTransform((0, 0, 0), (15, 15, 15), 0.5, 2.0, 0.1)
acc = frustum.getAccessor()
for i in range(16):
    for j in range(16):
        for k in range(16):
            acc.setValueOn((i, j, k), rng.uniform(0.0, 2.0))
vdb.write("tree.vdb", grids=[tree, frustum], metadata={"creator": "make_fixtures.py"})

# A coloured smoke: a density block with a vec3 `color` grid beside it (Blender's smoke
# colour), voxel size 0.1: warm (0.9, 0.6, 0.2) over the same block.
smoke = vdb.FloatGrid()
smoke.name = "density"
smoke.gridClass = vdb.GridClass.FOG_VOLUME
smoke.transform = vdb.createLinearTransform(voxelSize=0.1)
smoke.fill((0, 0, 0), (11, 11, 11), 0.8)
color = vdb.Vec3SGrid()
color.name = "color"
color.transform = vdb.createLinearTransform(voxelSize=0.1)
color.fill((0, 0, 0), (11, 11, 11), (0.9, 0.6, 0.2))
vdb.write("coloured_smoke.vdb", grids=[smoke, color], metadata={"creator": "make_fixtures.py"})

# A three-frame sequence (blob_0001.vdb .. blob_0003.vdb): a Gaussian puff of density that
# drifts along +x by two voxels a frame and grows a little, voxel size 0.1; beside it a
# cell-centred `velocity` grid of (0.1 x frame, 0, 0) over the puff (each frame its own).
for frame in (1, 2, 3):
    blob = vdb.FloatGrid()
    blob.name = "density"
    blob.gridClass = vdb.GridClass.FOG_VOLUME
    blob.transform = vdb.createLinearTransform(voxelSize=0.1)
    acc = blob.getAccessor()
    cx, r = 10 + 2 * frame, 5.0 + 0.5 * frame
    for i in range(0, 32):
        for j in range(0, 20):
            for k in range(0, 20):
                d2 = (i - cx) ** 2 + (j - 10) ** 2 + (k - 10) ** 2
                v = math.exp(-d2 / (r * r))
                if v > 0.01:
                    acc.setValueOn((i, j, k), v)
    vel = vdb.Vec3SGrid()
    vel.name = "velocity"
    vel.transform = blob.transform
    vel.fill((0, 0, 0), (31, 19, 19), (0.1 * frame, 0.0, 0.0))
    vdb.write(
        f"blob_{frame:04}.vdb", grids=[blob, vel], metadata={"creator": "make_fixtures.py"}
    )

# A grid of many root tiles: 16^3 tiles of 4096^3 voxels (2.8e14 voxels of 1.0), the shape
# of a mutated file that made every majorant cell's range query walk all 4096 root entries
# (minutes for a 16x16 render).
roots = vdb.FloatGrid()
roots.name = "density"
roots.gridClass = vdb.GridClass.FOG_VOLUME
roots.fill((0, 0, 0), (65535, 65535, 65535), 1.0)
roots.transform = vdb.createLinearTransform(voxelSize=1.0)
vdb.write("root_tiles.vdb", grids=[roots], metadata={"creator": "make_fixtures.py"})

# A Blender smoke cache's colour as Mantaflow writes it: three float grids color_r, color_g,
# color_b beside the density (a 16^3 ball: red on one side, blue on the other), with the
# grid metadata Blender's caches carry (file_base_resolution), which marks the file Z-up.
ball = vdb.FloatGrid()
ball.name = "density"
ball.gridClass = vdb.GridClass.FOG_VOLUME
channels = {c: vdb.FloatGrid() for c in ("color_r", "color_g", "color_b")}
acc = ball.getAccessor()
caccs = {c: g.getAccessor() for c, g in channels.items()}
for i in range(16):
    for j in range(16):
        for k in range(16):
            d = math.dist((i, j, k), (7.5, 7.5, 7.5))
            if d < 7.5:
                acc.setValueOn((i, j, k), 1.0 - d / 7.5)
                caccs["color_r"].setValueOn((i, j, k), i / 15.0)
                caccs["color_g"].setValueOn((i, j, k), 0.2)
                caccs["color_b"].setValueOn((i, j, k), 1.0 - i / 15.0)
grids = [ball]
for c, g in channels.items():
    g.name = c
    grids.append(g)
for g in grids:
    g.transform = vdb.createLinearTransform(voxelSize=0.1)
    g["file_base_resolution"] = (16, 16, 16)
vdb.write("blender_colour.vdb", grids=grids)

# Velocity grids holding a known linear field of world position, v(p) = A p + b, under a
# voxel size of 0.1 and a translation: one staggered as Blender writes `velocity` (component
# c of voxel i sampled at the face below it, index i - 1/2 along c), one cell-centred as
# Houdini's `vel` (sampled at the voxel centre). A density block covers both.
A = [[0.5, -0.25, 0.125], [0.75, 1.5, -0.5], [-0.25, 0.375, -1.0]]
b = [0.2, -0.4, 0.3]
h, origin = 0.1, (0.3, -0.2, 0.1)


def velocity(p):
    return [sum(A[r][c] * p[c] for c in range(3)) + b[r] for r in range(3)]


def world(ijk):
    return [origin[a] + h * ijk[a] for a in range(3)]


fields = []
for name, staggered in [("vel_staggered", True), ("vel_centred", False)]:
    g = vdb.Vec3SGrid()
    g.name = name
    g.gridClass = vdb.GridClass.STAGGERED if staggered else vdb.GridClass.UNKNOWN
    g.transform = vdb.createLinearTransform(
        [[h, 0, 0, 0], [0, h, 0, 0], [0, 0, h, 0], [origin[0], origin[1], origin[2], 1]]
    )
    acc = g.getAccessor()
    for i in range(0, 12):
        for j in range(0, 12):
            for k in range(0, 12):
                v = []
                for c in range(3):
                    at = [i, j, k]
                    if staggered:
                        at[c] -= 0.5
                    v.append(velocity(world(at))[c])
                acc.setValueOn((i, j, k), tuple(v))
    fields.append(g)
block = vdb.FloatGrid()
block.name = "density"
block.gridClass = vdb.GridClass.FOG_VOLUME
block.transform = fields[0].transform
block.fill((0, 0, 0), (11, 11, 11), 1.0)
vdb.write("velocity_linear.vdb", grids=fields + [block], metadata={"creator": "make_fixtures.py"})
