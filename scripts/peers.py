#!/usr/bin/env python3
"""Efficiency against other renderers on the two shipped Blender assets (issue 11's table):
nulltrack (default progressive majorant, the exact grid from a bake, one global majorant),
Mitsuba 3 (scalar_rgb, volpath) and Cycles (null scattering and ray marching), each timed as
a whole process, one after the other, --runs times; relMSE against a 1024-spp Mitsuba render.
Efficiency = 1 / (relMSE x median wall seconds).

    scripts/peers.sh [--runs 3] [--out DIR]      # sets up the Python it needs, then this

Settings (docs/measurements.md, "Efficiency against other renderers"): 256x256, 64 spp, path depth 16 (nulltrack's
max_depth; Mitsuba's max_depth 17, which counts the camera vertex; Cycles' volume bounces 15,
which count after the first scattering), smoke plume at density scale 15, cloud at 10, the
scenes' sun as a directional light (angular radius 0: Mitsuba has no sun disc) and constant
environment, 2 threads, box pixel filter. Cycles: Principled Volume with a black absorption
colour (sigma_t = density x value, albedo = its colour), Standard view transform, no adaptive
sampling, denoising, light threshold or clamping. Mitsuba reads the grid as a dense .vol
(`nulltrack export-vol`), Cycles reads the .vdb itself."""
import argparse, json, math, os, statistics, subprocess, sys, time, tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NT = os.path.join(ROOT, "target", "release", "nulltrack")
ASSETS = {"smoke": ("plume_vdb", 15.0), "cloud": ("cloud_vdb", 10.0)}
RES, SPP, DEPTH, REF_SPP = 256, 64, 16, 1024
# The fire rows (--fire): the shipped explosion at half its resolution. Its emission alone (sun
# and sky off), Cycles 5.3 against nulltrack in both emission looks and both conventions
# (sigma_a * Le, and Principled Volume's coefficient), channel means compared; then with its
# sun and sky, efficiency against a nulltrack reference (fire_efficiency).
FIRE = {"scene": "fire", "scale": 16.0, "res": (200, 260), "spp": 256, "depth": 32}
# The procedural row (--procedural): a 2 m cube of fine, high-contrast fbm (5 octaves from
# frequency 6, thresholded so that about half the cube is empty), no file. Cycles 5.3 renders
# Blender's Noise Texture through its unbiased null scattering (a majorant octree it fills by
# evaluating the shader at random points) and through ray marching at 10x and 20x smaller
# steps than its default (its own reference: the two agree when the steps are small enough);
# nulltrack renders a matched fbm progressively and under the interval bound (`bench
# accuracy`). Each bias is the image mean over its own reference's. Cycles at 80x80 and 64 spp
# (image means need no more; ray marching at a twentieth of its step costs 20x), nulltrack at
# 160x160 and 256 spp.
PROC = {"res": (160, 160), "spp": 256, "cycles_res": (80, 80), "cycles_spp": 64,
        "frequency": 6.0, "octaves": 5, "density": 20.0, "step_rates": (0.1, 0.05), "depth": 16}


def scene_of(asset):
    name, scale = (FIRE["scene"], FIRE["scale"]) if asset.startswith("fire") else ASSETS[asset]
    path = os.path.join(ROOT, "scenes", name + ".toml")
    with open(path, "rb") as f:
        s = tomllib.load(f)
    node = s["density"]["nodes"][s["density"]["output"]]
    s["vdb"] = os.path.join(ROOT, "scenes", node["file"])
    s["medium"]["density_scale"] = scale
    s["path"] = path
    return s


# --- the renderers, each run in a process of its own: `peers.py RENDERER ASSET SPP SEED OUT`

def render_mitsuba(s, spp, seed, out, vol):
    import mitsuba as mi
    mi.set_variant("scalar_rgb")
    T = mi.ScalarTransform4f
    with open(vol + ".json") as f:
        lo, hi = json.load(f)
    cam, med, sun = s["camera"], s["medium"], s["sun"]
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "volpath", "max_depth": DEPTH + 1},
        "sensor": {
            "type": "perspective", "fov": cam["fov"], "fov_axis": "y",
            "to_world": T().look_at(origin=cam["eye"], target=cam["target"], up=cam["up"]),
            "film": {"type": "hdrfilm", "width": RES, "height": RES,
                     "rfilter": {"type": "box"}, "pixel_format": "rgb"},
            "sampler": {"type": "independent", "sample_count": spp, "seed": seed},
        },
        "sky": {"type": "constant",
                "radiance": {"type": "rgb", "value": s["environment"]["radiance"]}},
        "sun": {"type": "directional", "direction": sun["direction"],
                "irradiance": {"type": "rgb", "value": sun["irradiance"]}},
        "box": {
            "type": "cube", "bsdf": {"type": "null"},
            "to_world": T().translate([(a + b) / 2 for a, b in zip(lo, hi)])
                           .scale([(b - a) / 2 for a, b in zip(lo, hi)]),
            "interior": {
                "type": "heterogeneous",
                "sigma_t": {"type": "gridvolume", "filename": vol,
                            "to_world": T().translate(lo).scale([b - a for a, b in zip(lo, hi)])},
                "scale": med["density_scale"],
                "albedo": {"type": "rgb", "value": med["albedo"]},
                "phase": {"type": "hg", "g": med["g"]},
            },
        },
    })
    mi.util.write_bitmap(out, mi.render(scene), write_async=False)


def set_attribute(node, name, value):
    """A Principled Volume attribute: a string socket in Blender 5, a property in 3.4."""
    if name in node.inputs:
        node.inputs[name].default_value = value
    else:
        setattr(node, name.lower().replace(" ", "_"), value)


def render_cycles(s, spp, seed, out, biased, half_voxel=0.0, res=(RES, RES), depth=DEPTH,
                  guided=False):
    """`half_voxel`: Blender 3.4 puts voxel ijk's value at index ijk + 0.5 (Cycles 5 at ijk,
    as OpenVDB does), so its volume is moved back by that much. `guided`: Cycles' volume path
    guiding (Open PGL) on."""
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    med = s["medium"]

    volume = bpy.data.volumes.new("medium")
    volume.filepath = s["vdb"]
    obj = bpy.data.objects.new("medium", volume)
    obj.location = [-half_voxel] * 3
    scene.collection.objects.link(obj)
    mat = bpy.data.materials.new("medium")
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    pv = nodes.new("ShaderNodeVolumePrincipled")
    pv.inputs["Color"].default_value = (*med["albedo"], 1.0)
    pv.inputs["Density"].default_value = med["density_scale"]
    pv.inputs["Anisotropy"].default_value = med["g"]
    pv.inputs["Absorption Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    if "emission" in s:
        # Blackbody emission, the temperature grid scaled as the scene's kelvin node scales
        # it; as a coefficient (blackbody intensity 1: nulltrack's convention =
        # "coefficient"), or weighted by absorption so that it is nulltrack's sigma_a * Le:
        # intensity = density grid x density scale x (1 - albedo).
        kelvin = s["density"]["nodes"][s["emission"]["temperature"]]
        pv.inputs["Temperature"].default_value = kelvin.get("value_scale", 1.0)
        set_attribute(pv, "Temperature Attribute", kelvin["grid"])
        pv.inputs["Blackbody Intensity"].default_value = 1.0
    if "emission" in s and s["emission"].get("convention") != "coefficient":
        attr = nodes.new("ShaderNodeAttribute")
        attr.attribute_name = "density"
        weight = nodes.new("ShaderNodeMath")
        weight.operation = "MULTIPLY"
        weight.inputs[1].default_value = med["density_scale"] * (1.0 - med["albedo"][0])
        mat.node_tree.links.new(attr.outputs["Fac"], weight.inputs[0])
        mat.node_tree.links.new(weight.outputs["Value"], pv.inputs["Blackbody Intensity"])
    output = nodes.new("ShaderNodeOutputMaterial")
    mat.node_tree.links.new(pv.outputs["Volume"], output.inputs["Volume"])
    volume.materials.append(mat)

    light_and_frame(scene, s)
    cycles_render(scene, spp, seed, out, res, depth, biased, guided=guided)


def light_and_frame(scene, s):
    """The scene's constant environment, its sun (a sun lamp's strength is its irradiance;
    it shines along its local -Z) and its camera."""
    import bpy
    from mathutils import Vector
    cam, sun = s["camera"], s["sun"]
    world = bpy.data.worlds.new("environment")
    world.use_nodes = True
    bg = world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (*s["environment"]["radiance"], 1.0)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world

    e = max(sun["irradiance"])
    if e > 0.0:
        lamp = bpy.data.lights.new("sun", "SUN")
        lamp.energy = e
        lamp.color = [c / e for c in sun["irradiance"]]
        lamp.angle = 0.0
        lamp_obj = bpy.data.objects.new("sun", lamp)
        lamp_obj.rotation_euler = Vector(sun["direction"]).to_track_quat("-Z", "Y").to_euler()
        scene.collection.objects.link(lamp_obj)

    camera = bpy.data.cameras.new("camera")
    camera.lens_unit = "FOV"
    camera.sensor_fit = "VERTICAL"
    camera.angle = math.radians(cam["fov"])
    cam_obj = bpy.data.objects.new("camera", camera)
    cam_obj.location = cam["eye"]
    look = Vector(cam["target"]) - Vector(cam["eye"])
    cam_obj.rotation_euler = look.to_track_quat("-Z", "Y").to_euler()
    scene.collection.objects.link(cam_obj)
    scene.camera = cam_obj


def cycles_render(scene, spp, seed, out, res, depth, biased, step_rate=1.0, max_steps=None,
                  guided=False):
    """Renders `scene` with Cycles as docs/measurements.md's settings say: CPU, 2 threads, no adaptive
    sampling, denoising, light threshold or clamping, box filter, Standard view, 32-bit EXR.
    `biased` ray-marches at `step_rate` (Blender 3.4 always does), else null scattering;
    `guided` turns volume path guiding on (its defaults: training over the first 128
    samples)."""
    import bpy
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = spp
    c.seed = seed
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.light_sampling_threshold = 0.0
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.max_bounces = depth
    c.volume_bounces = depth - 1
    c.transparent_max_bounces = 64
    if hasattr(c, "volume_biased"):
        c.volume_biased = biased
    c.volume_step_rate = step_rate
    if max_steps is not None:
        c.volume_max_steps = max_steps
    if guided:
        c.use_guiding = True
        c.use_volume_guiding = True
        c.use_surface_guiding = False
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2
    scene.render.resolution_x, scene.render.resolution_y = res
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.filepath = out
    bpy.ops.render.render(write_still=True)


def render_cycles_noise(spp, seed, out, step_rate):
    """PROC's cube in Cycles 5.3: density = scale x map_range(noise fac, 0.5 .. 0.6), the
    Noise Texture in object space (5 octaves: detail 4, roughness 0.5, lacunarity 2,
    normalized, so its fac is 0.5 + noise / 2 over the octaves' amplitude sum)."""
    import bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    bpy.ops.mesh.primitive_cube_add(size=2.0)
    cube = bpy.context.active_object
    mat = bpy.data.materials.new("noise")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    coords = nodes.new("ShaderNodeTexCoord")
    noise = nodes.new("ShaderNodeTexNoise")
    noise.noise_dimensions = "3D"
    noise.inputs["Scale"].default_value = PROC["frequency"]
    noise.inputs["Detail"].default_value = PROC["octaves"] - 1
    noise.inputs["Roughness"].default_value = 0.5
    noise.inputs["Lacunarity"].default_value = 2.0
    links.new(coords.outputs["Object"], noise.inputs["Vector"])
    remap = nodes.new("ShaderNodeMapRange")
    remap.inputs["From Min"].default_value = 0.5
    remap.inputs["From Max"].default_value = 0.6
    remap.clamp = True
    links.new(noise.outputs["Fac"], remap.inputs["Value"])
    pv = nodes.new("ShaderNodeVolumePrincipled")
    pv.inputs["Color"].default_value = (0.9, 0.9, 0.9, 1.0)
    pv.inputs["Absorption Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    scale = nodes.new("ShaderNodeMath")
    scale.operation = "MULTIPLY"
    scale.inputs[1].default_value = PROC["density"]
    links.new(remap.outputs["Result"], scale.inputs[0])
    links.new(scale.outputs["Value"], pv.inputs["Density"])
    output = nodes.new("ShaderNodeOutputMaterial")
    links.new(pv.outputs["Volume"], output.inputs["Volume"])
    cube.data.materials.append(mat)
    light_and_frame(scene, procedural_scene())
    marched = step_rate > 0.0
    cycles_render(scene, spp, seed, out, PROC["cycles_res"], PROC["depth"], marched,
                  step_rate if marched else 1.0, 100000 if marched else None)


def procedural_scene():
    """PROC's cube as a nulltrack scene: fbm thresholded where Blender's normalized fac lies
    in 0.5 .. 0.6, i.e. where fbm / (its amplitude sum, 1.9375) lies in 0 .. 0.2."""
    a = sum(0.5 ** o for o in range(PROC["octaves"]))
    return {
        "camera": {"eye": [0.0, -4.5, 1.2], "target": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0],
                   "fov": 30.0, "resolution": list(PROC["res"])},
        "sun": {"direction": [-0.6, 0.35, -0.75], "irradiance": [3.2, 3.0, 2.7]},
        "environment": {"radiance": [0.22, 0.28, 0.38]},
        "medium": {"density_scale": PROC["density"], "albedo": [0.9, 0.9, 0.9], "g": 0.0},
        "render": {"spp": PROC["spp"], "pass_spp": 4, "max_depth": PROC["depth"],
                   "majorant": {"kind": "grid", "source": "progressive"}},
        "density": {"output": "cube_noise", "nodes": {
            "cube": {"kind": "box", "size": [2.0, 2.0, 2.0]},
            "noise": {"kind": "fbm", "frequency": PROC["frequency"],
                      "octaves": PROC["octaves"]},
            "contrast": {"kind": "remap", "input": "noise", "from": [0.0, 0.2 * a]},
            "cube_noise": {"kind": "mul", "inputs": ["cube", "contrast"]}}},
    }


def toml_of(value, table=""):
    """A scene dictionary as TOML (tables of tables, arrays of numbers and strings)."""
    plain = {k: v for k, v in value.items() if not isinstance(v, dict)}
    lines = [f"[{table}]"] if table and plain else []
    lines += [f"{k} = {json.dumps(v)}" for k, v in plain.items()]
    for k, v in value.items():
        if isinstance(v, dict):
            lines += ["", *toml_of(v, f"{table}.{k}" if table else k)]
    return lines


def procedural(args):
    """Cycles 5.3's bias on fine procedural noise beside nulltrack's, each against its own
    reference: image means per channel."""
    cycles = {}
    runs = [("null scattering", 0.0)] + [(f"ray marching at step rate {r}", r)
                                         for r in PROC["step_rates"]]
    for seed, (name, rate) in enumerate(runs, start=1):
        out = os.path.join(args.out, f"noise_cycles_{rate}.exr")
        start = time.perf_counter()
        subprocess.run([sys.executable, os.path.abspath(__file__), "cycles_noise", "-",
                        str(PROC["cycles_spp"]), str(seed), out, str(rate),
                        str(PROC["frequency"])],
                       check=True, capture_output=True)
        cycles[name] = channel_means(out)
        print(f"Cycles 5.3 {name}: {time.perf_counter() - start:.1f} s, image mean "
              f"{cycles[name][0]:.4f} {cycles[name][1]:.4f} {cycles[name][2]:.4f}", flush=True)
    finest = runs[-1][0]
    for name, _ in runs[:-1]:
        ratio = cycles[name] / cycles[finest]
        print(f"Cycles 5.3 {name} / {finest}: {ratio[0]:.4f} {ratio[1]:.4f} {ratio[2]:.4f}",
              flush=True)
    path = os.path.join(args.out, "noise_cube.toml")
    with open(path, "w") as f:
        f.write("\n".join(toml_of(procedural_scene())) + "\n")
    log = subprocess.run([NT, "bench", "accuracy", path, "--spp", str(PROC["spp"]),
                          "--pass-spp", "4"], check=True, capture_output=True, text=True)
    print("nulltrack, progressive against the interval bound (bench accuracy):\n" + log.stdout,
          flush=True)


def nulltrack_cmd(s, spp, seed, out, majorant):
    cmd = [NT, "render", s["path"], "--res", f"{RES}x{RES}", "--spp", str(spp), "--seed",
           str(seed), "--no-png", "-o", out, "--set", f"render.max_depth={DEPTH}",
           "--set", f"medium.density_scale={s['medium']['density_scale']}",
           "--set", "sun.angular_radius=0"]
    return cmd + ["--set", f"render.majorant={majorant}"]


RENDERERS = {
    "nulltrack default (progressive)": ("nulltrack", '{ kind = "grid", source = "progressive" }'),
    "nulltrack, grid from the bake": ("nulltrack", '{ kind = "grid", source = "bake" }'),
    "nulltrack, global majorant": ("nulltrack", '{ kind = "global" }'),
    "Mitsuba 3 scalar_rgb": ("mitsuba", None),
    "Cycles unbiased (null scattering)": ("cycles", False),
    "Cycles biased (ray marching)": ("cycles", True),
    "Cycles unbiased, volume path guiding": ("cycles", "guided"),
    "Blender 3.4.1 Cycles (ray marching)": ("cycles34", None),
}


def command(renderer, asset, spp, seed, out, work):
    kind, option = RENDERERS[renderer]
    s = scene_of(asset)
    if kind == "nulltrack":
        return nulltrack_cmd(s, spp, seed, out, option)
    if kind == "cycles34":
        # Debian's blender 3.4.1, running this file in its own Python.
        return ["blender", "-b", "--factory-startup", "--python-exit-code", "1", "--python",
                os.path.abspath(__file__), "--", kind, asset, str(spp), str(seed), out,
                "null", work]
    return [sys.executable, os.path.abspath(__file__), kind, asset, str(spp), str(seed), out,
            json.dumps(option), work]


def relmse(img, ref):
    line = subprocess.run([NT, "compare", img, ref], check=True, capture_output=True,
                          text=True).stdout.splitlines()[0]
    return float(line.split("relMSE ")[1].split()[0])


def png(exrs, out):
    """The images side by side, in sRGB."""
    import mitsuba as mi
    import numpy as np
    mi.set_variant("scalar_rgb")
    row = np.hstack([np.array(mi.Bitmap(p), dtype=np.float32)[..., :3] for p in exrs])
    mi.Bitmap(row).convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, True).write(out)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--out", default="peers")
    ap.add_argument("--png", help="write the 64-spp images side by side here (DIR/ASSET.png)")
    ap.add_argument("--procedural", action="store_true",
                    help="only the procedural row: Cycles 5.3's bias on fine noise against "
                         "its ray marching, beside nulltrack's against its interval bound")
    ap.add_argument("--frequency", type=float, default=PROC["frequency"],
                    help="the procedural row's noise frequency (its finest octave is 16x it)")
    ap.add_argument("--fire", action="store_true",
                    help="only the fire rows: emission against Cycles 5.3 in both looks and "
                         "conventions, then efficiency with the sun and sky")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)
    if args.procedural:
        PROC["frequency"] = args.frequency
        return procedural(args)
    if args.fire:
        fire(args)
        return fire_efficiency(args)
    rows = []
    for asset in ASSETS:
        s = scene_of(asset)
        vol = os.path.join(args.out, f"{asset}.vol")
        if not os.path.exists(vol):
            log = subprocess.run([NT, "export-vol", s["vdb"], "-o", vol], check=True,
                                 capture_output=True, text=True).stdout
            box = log.split("filling the box [")[1]
            lo, hi = (json.loads("[" + b.split("]")[0] + "]") for b in box.split(" .. ["))
            with open(vol + ".json", "w") as f:
                json.dump([lo, hi], f)
        ref = os.path.join(args.out, f"ref_{asset}.exr")
        if not os.path.exists(ref):
            print(f"{asset}: Mitsuba reference, {REF_SPP} spp ...", flush=True)
            subprocess.run(command("Mitsuba 3 scalar_rgb", asset, REF_SPP, 1000, ref, args.out),
                           check=True)
        shown = []
        for renderer in RENDERERS:
            walls, errs = [], []
            for run in range(args.runs):
                tag = "".join(ch for ch in renderer if ch.isalnum())
                img = os.path.join(args.out, f"{asset}_{tag}_{run}.exr")
                start = time.perf_counter()
                subprocess.run(command(renderer, asset, SPP, run + 1, img, args.out),
                               check=True, capture_output=True)
                walls.append(time.perf_counter() - start)
                errs.append(relmse(img, ref))
            wall, err = statistics.median(walls), statistics.median(errs)
            rows.append((asset, renderer, wall, err, 1.0 / (err * wall)))
            shown.append(img)
            print(f"{asset:6} {renderer:34} wall {wall:6.2f} s  relMSE {err:.3e}  "
                  f"efficiency {1.0 / (err * wall):6.1f}", flush=True)
        if args.png:
            os.makedirs(args.png, exist_ok=True)
            png([shown[0], shown[3], shown[4], shown[5], ref],
                os.path.join(args.png, f"peers_{asset}.png"))
    print("\n| renderer | smoke wall s | smoke relMSE | smoke efficiency | cloud wall s "
          "| cloud relMSE | cloud efficiency |\n|---|---|---|---|---|---|---|")
    for renderer in RENDERERS:
        cells = [f"{w:.2f} | {e:.2e} | {f:.0f}" for a in ASSETS
                 for (a2, r, w, e, f) in rows if a2 == a and r == renderer]
        print(f"| {renderer} | " + " | ".join(cells) + " |")
    best = {a: max(f for (a2, r, _, _, f) in rows if a2 == a and "nulltrack" not in r)
            for a in ASSETS}
    for a in ASSETS:
        ours = next(f for (a2, r, _, _, f) in rows if a2 == a and r.endswith("(progressive)"))
        print(f"{a}: nulltrack default / best peer = {ours / best[a]:.2f}x")


def channel_means(exr):
    import mitsuba as mi
    import numpy as np
    mi.set_variant("scalar_rgb")
    return np.array(mi.Bitmap(exr), dtype=np.float64)[..., :3].reshape(-1, 3).mean(0)


def fire(args):
    """The explosion's emission (sun and sky off): Cycles 5.3 (null scattering) against
    nulltrack with the default look and with Blender's, each channel's image mean."""
    w, h = FIRE["res"]
    s = scene_of("fire")
    for convention in ("absorption", "coefficient"):
        cycles = os.path.join(args.out, f"fire_cycles_{convention}.exr")
        start = time.perf_counter()
        subprocess.run([sys.executable, os.path.abspath(__file__), "cycles", "fire",
                        str(FIRE["spp"]), "1", cycles, convention, args.out], check=True,
                       capture_output=True)
        print(f"Cycles 5.3, emission {convention}: {time.perf_counter() - start:.1f} s",
              flush=True)
        ref = channel_means(cycles)
        for look in ("interpolated", "blender"):
            img = os.path.join(args.out, f"fire_{convention}_{look}.exr")
            start = time.perf_counter()
            subprocess.run([NT, "render", s["path"], "--res", f"{w}x{h}", "--spp",
                            str(FIRE["spp"]), "--no-png", "-o", img,
                            "--set", f"render.max_depth={FIRE['depth']}",
                            "--set", "sun.irradiance=[0, 0, 0]",
                            "--set", "environment.radiance=[0, 0, 0]",
                            "--set", f"emission.convention=\"{convention}\"",
                            "--set", f"emission.look=\"{look}\""], check=True,
                           capture_output=True)
            ratio = ref / channel_means(img)
            print(f"fire emission {convention:11}, look {look:12}: Cycles / nulltrack per "
                  f"channel {ratio[0]:.4f} {ratio[1]:.4f} {ratio[2]:.4f} "
                  f"({time.perf_counter() - start:.1f} s)", flush=True)


def fire_efficiency(args):
    """The explosion with its sun and sky, as Cycles 5.3 renders it (absorption-weighted
    emission, which Blender's look matches): nulltrack in Blender's look, tracking alone and
    with the emission sampled as a light, against Cycles, each timed as a whole process
    --runs times at 64 spp; relMSE against a 1024-spp nulltrack render (Blender's look,
    another seed)."""
    w, h = FIRE["res"]
    s = scene_of("fire")

    def nulltrack(spp, seed, out, sampling):
        return [NT, "render", s["path"], "--res", f"{w}x{h}", "--spp", str(spp), "--seed",
                str(seed), "--no-png", "-o", out, "--set", f"render.max_depth={FIRE['depth']}",
                "--set", 'emission.look="blender"', "--set", f'emission.sampling="{sampling}"']

    ref = os.path.join(args.out, "fire_ref.exr")
    if not os.path.exists(ref):
        print(f"fire: nulltrack reference, {REF_SPP} spp ...", flush=True)
        subprocess.run(nulltrack(REF_SPP, 1000, ref, "tracking"), check=True,
                       capture_output=True)
    rows, shown = [], []
    for name, cmd in [
        ("nulltrack, Blender's look", lambda seed, out: nulltrack(SPP, seed, out, "tracking")),
        ("nulltrack, Blender's look, emission as a light",
         lambda seed, out: nulltrack(SPP, seed, out, "light")),
        ("Cycles 5.3 unbiased (null scattering)",
         lambda seed, out: [sys.executable, os.path.abspath(__file__), "cycles", "fire_lit",
                            str(SPP), str(seed), out, "absorption", args.out]),
    ]:
        walls, errs = [], []
        for run in range(args.runs):
            img = os.path.join(args.out, f"fire_{''.join(c for c in name if c.isalnum())}_{run}.exr")
            start = time.perf_counter()
            subprocess.run(cmd(run + 1, img), check=True, capture_output=True)
            walls.append(time.perf_counter() - start)
            errs.append(relmse(img, ref))
        wall, err = statistics.median(walls), statistics.median(errs)
        rows.append((name, wall, err, 1.0 / (err * wall)))
        shown.append(img)
        print(f"fire {name:48} wall {wall:6.2f} s  relMSE {err:.3e}  "
              f"efficiency {1.0 / (err * wall):6.1f}", flush=True)
    print(f"fire: nulltrack (tracking) / Cycles 5.3 = {rows[0][3] / rows[2][3]:.2f}x")
    if args.png:
        os.makedirs(args.png, exist_ok=True)
        png(shown + [ref], os.path.join(args.png, "peers_fire.png"))


def voxel_size(vdb):
    info = json.loads(subprocess.run([NT, "info", vdb, "--json"], check=True,
                                     capture_output=True, text=True).stdout)
    return next(g["voxel_size"][0] for g in info["grids"] if g["name"] == "density")


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    if argv and argv[0] == "cycles_noise":
        PROC["frequency"] = float(argv[6])
        render_cycles_noise(int(argv[2]), int(argv[3]), argv[4], float(argv[5]))
    elif argv and argv[0] in ("mitsuba", "cycles", "cycles34"):
        kind, asset, spp, seed, out, option, work = argv[:7]
        s = scene_of(asset)
        if asset in ("fire", "fire_lit"):
            s["emission"]["convention"] = option.strip('"')
            if asset == "fire":
                s["sun"]["irradiance"] = [0.0, 0.0, 0.0]
                s["environment"]["radiance"] = [0.0, 0.0, 0.0]
            render_cycles(s, int(spp), int(seed), out, False, res=FIRE["res"],
                          depth=FIRE["depth"])
        elif kind == "mitsuba":
            render_mitsuba(s, int(spp), int(seed), out, os.path.join(work, f"{asset}.vol"))
        elif kind == "cycles":
            option = json.loads(option)
            render_cycles(s, int(spp), int(seed), out, option is True, guided=option == "guided")
        else:
            render_cycles(s, int(spp), int(seed), out, True, 0.5 * voxel_size(s["vdb"]))
    else:
        main()
