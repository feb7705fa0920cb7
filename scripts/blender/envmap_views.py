"""Renders what Blender's Cycles sees of a lat-long environment map along given directions.

    blender -b --factory-startup --python-exit-code 1 \
        --python scripts/blender/envmap_views.py -- MAP.exr OUT_DIR NAME:AZIMUTH_DEG ...

For each NAME:AZIMUTH a 4x4 image (1 sample, no denoising, the map read with closest-pixel
interpolation) from a camera at the origin looking horizontally at that azimuth, measured
anticlockwise from +x seen from above (z up), with a field of view of 0.01 rad, written as
OUT_DIR/NAME.exr (linear). The test suite compares them with nulltrack's renders of the same
views (tests/environment.rs).
"""
import math
import sys

import bpy

args = sys.argv[sys.argv.index("--") + 1:]
map_path, out_dir, views = args[0], args[1], args[2:]

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.samples = 1
scene.cycles.use_denoising = False
scene.render.resolution_x = 4
scene.render.resolution_y = 4
scene.render.resolution_percentage = 100
scene.render.image_settings.file_format = "OPEN_EXR"
scene.render.image_settings.color_depth = "32"

world = bpy.data.worlds.new("map")
scene.world = world
world.use_nodes = True
nodes = world.node_tree.nodes
texture = nodes.new("ShaderNodeTexEnvironment")
texture.image = bpy.data.images.load(map_path)
texture.interpolation = "Closest"
world.node_tree.links.new(texture.outputs["Color"], nodes["Background"].inputs["Color"])

camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
camera.data.angle = 0.01
scene.collection.objects.link(camera)
scene.camera = camera
for view in views:
    name, azimuth = view.split(":")
    # A camera looks along its local -z: tilted up by 90 degrees it looks along +y, and
    # turned about z by (azimuth - 90) degrees along the azimuth.
    camera.rotation_euler = (math.pi / 2, 0.0, math.radians(float(azimuth) - 90.0))
    scene.render.filepath = f"{out_dir}/{name}.exr"
    bpy.ops.render.render(write_still=True)
