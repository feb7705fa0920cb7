#!/usr/bin/env python3
"""Renders one baked grid with nulltrack and with Mitsuba 3 (scalar_rgb, `pip install mitsuba`)
under the same camera, constant environment, medium and path depth, times both in this one
command, and checks that the images agree within their noise (nulltrack compare's mean z^2).

    scripts/compare_mitsuba.py [--res 256] [--spp 64] [--grid-res 64] [--out DIR]

The grid is scenes/procedural_cloud.toml baked so that its longest side has --grid-res voxels,
exported as a Mitsuba .vol with `nulltrack export-vol`. Mitsuba's max_depth counts path
vertices (2 is single scattering), so it gets nulltrack's max_depth + 1."""
import argparse, os, re, subprocess, sys, time, tomllib

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ap = argparse.ArgumentParser()
ap.add_argument("--res", type=int, default=256)
ap.add_argument("--spp", type=int, default=64)
ap.add_argument("--grid-res", type=int, default=64)
ap.add_argument("--max-depth", type=int, default=64)
ap.add_argument("--albedo", type=float, help="override the scene's albedo (0 checks extinction alone)")
ap.add_argument("--out", default="/tmp/nulltrack-mitsuba")
args = ap.parse_args()
os.makedirs(args.out, exist_ok=True)

subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=root, check=True)
nt = os.path.join(root, "target", "release", "nulltrack")
scene_path = os.path.join(root, "scenes", "procedural_cloud.toml")
with open(scene_path, "rb") as f:
    scene = tomllib.load(f)

def run(*cmd):
    return subprocess.run([nt, *cmd], check=True, capture_output=True, text=True).stdout

# The medium's support box (from a bake at a coarse size) fixes the voxel size.
vdb = os.path.join(args.out, "grid.vdb")
vol = os.path.join(args.out, "grid.vol")
run("bake", scene_path, "--voxel-size", "0.1", "-o", vdb)
m = re.search(r"filling the box \[(.*)\] \.\. \[(.*)\]", run("export-vol", vdb, "-o", vol))
lo, hi = ([float(v) for v in g.split(",")] for g in m.groups())
h = max(b - a for a, b in zip(lo, hi)) / args.grid_res
run("bake", scene_path, "--voxel-size", str(h), "-o", vdb)
m = re.search(r"(\d+)x(\d+)x(\d+) voxels filling the box \[(.*)\] \.\. \[(.*)\]", run("export-vol", vdb, "-o", vol))
dims = m.group(1, 2, 3)
lo, hi = ([float(v) for v in g.split(",")] for g in m.group(4, 5))

cam, med = scene["camera"], scene["medium"]
if args.albedo is not None:
    med["albedo"] = [args.albedo] * 3
env = scene["environment"]["radiance"]
nt_scene = os.path.join(args.out, "nulltrack.toml")
with open(nt_scene, "w") as f:
    f.write(f"""[camera]
eye = {cam['eye']}
target = {cam['target']}
up = {cam['up']}
fov = {cam['fov']}
resolution = [{args.res}, {args.res}]
[environment]
radiance = {env}
[medium]
density_scale = {med['density_scale']}
albedo = {med['albedo']}
g = {med['g']}
[render]
spp = {args.spp}
pass_spp = {args.spp}
max_depth = {args.max_depth}
[density]
output = "grid"
[density.nodes.grid]
kind = "vdb"
file = "grid.vdb"
""")
def render_nulltrack(seed):
    exr = os.path.join(args.out, f"nulltrack{seed}.exr")
    t = time.time()
    subprocess.run([nt, "render", nt_scene, "-o", exr, "--seed", str(seed)], check=True, capture_output=True)
    return exr, time.time() - t

import mitsuba as mi
import numpy as np
mi.set_variant("scalar_rgb")
T = mi.ScalarTransform4f
center = [(a + b) / 2 for a, b in zip(lo, hi)]
half = [(b - a) / 2 for a, b in zip(lo, hi)]

def render_mitsuba(seed):
    ms = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": args.max_depth + 1},
        "sensor": {
            "type": "perspective", "fov": cam["fov"], "fov_axis": "y",
            "to_world": T().look_at(origin=cam["eye"], target=cam["target"], up=cam["up"]),
            "film": {"type": "hdrfilm", "width": args.res, "height": args.res, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": args.spp, "seed": seed},
        },
        "sky": {"type": "constant", "radiance": {"type": "rgb", "value": env}},
        "box": {
            "type": "cube", "to_world": T().translate(center).scale(half), "bsdf": {"type": "null"},
            "interior": {
                "type": "heterogeneous",
                "sigma_t": {"type": "gridvolume", "filename": vol, "to_world": T().translate(lo).scale([b - a for a, b in zip(lo, hi)])},
                "scale": med["density_scale"],
                "albedo": {"type": "rgb", "value": med["albedo"]},
                "phase": {"type": "hg", "g": med["g"]},
            },
        },
    })
    t = time.time()
    img = mi.render(ms)
    elapsed = time.time() - t
    exr = os.path.join(args.out, f"mitsuba{seed}.exr")
    mi.util.write_bitmap(exr, img, write_async=False)
    return exr, elapsed

def rgb(path):
    return np.array(mi.Bitmap(path), dtype=np.float64)[..., :3]

(n1, t_nt), (n2, _) = render_nulltrack(1), render_nulltrack(2)
(m1, t_mi), (m2, _) = render_mitsuba(1), render_mitsuba(2)
cmp = run("compare", n1, m1, "--heat-map", os.path.join(args.out, "heat.png"))
N1, N2, M1, M2 = (rgb(p) for p in (n1, n2, m1, m2))
# Two independent renders per renderer: their difference measures each one's noise, so the
# squared difference of the averages can be judged against noise alone (ratio ~1: agree).
diff = np.mean(((N1 + N2) / 2 - (M1 + M2) / 2) ** 2)
noise = np.mean((N1 - N2) ** 2) / 4 + np.mean((M1 - M2) ** 2) / 4
print(f"grid {'x'.join(dims)} voxels (voxel size {h:.4f}), {args.res}x{args.res}, {args.spp} spp, max_depth {args.max_depth}, constant environment, albedo {med['albedo'][0]}")
print(f"nulltrack: {t_nt:.2f} s ({args.res * args.res * args.spp / t_nt:.0f} samples/s, including start-up)")
print(f"mitsuba  : {t_mi:.2f} s ({args.res * args.res * args.spp / t_mi:.0f} samples/s, scalar_rgb, scene load excluded)")
print(f"time ratio mitsuba / nulltrack: {t_mi / t_nt:.2f}")
print("nulltrack vs mitsuba (one render each):", cmp.strip().splitlines()[0].split("  mean z")[0])
print(f"squared difference of the two-render averages / their noise: {diff / noise:.3f} (1 when the renderers agree; {diff:.3e} / {noise:.3e})")
print(f"mean radiance: nulltrack {((N1 + N2) / 2).mean():.5f}, mitsuba {((M1 + M2) / 2).mean():.5f}")
