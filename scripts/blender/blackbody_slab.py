"""Renders, with Blender's Cycles, an emitting and absorbing slab at each of given temperatures.

    blender -b --factory-startup --python-exit-code 1 \
        --python scripts/blender/blackbody_slab.py -- OUT_DIR SPP KELVIN ...
    python3.13 scripts/blender/blackbody_slab.py -- OUT_DIR SPP KELVIN ...   # with bpy

The slab is a unit cube of Principled Volume that only absorbs and emits: density 1 (colour
and absorption colour black, so sigma_a = 1, no scattering), a uniform temperature, blackbody
intensity 1, nothing else in the scene (black world). An orthographic camera looks through it
face on, so each pixel sees `E (1 - exp(-1))` where `E` is Cycles' emission coefficient at that
temperature. Written as OUT_DIR/K<kelvin>.exr (8x8, linear, Standard view transform, no
denoising). The test suite compares them with nulltrack's render of the same slab
(tests/emission.rs): a nulltrack medium emits `sigma_a Le`, so at sigma_a = 1 the two agree
when `Le` is Cycles' `E`.
"""
import sys

import bpy

args = sys.argv[sys.argv.index("--") + 1:]
out_dir, spp, temperatures = args[0], int(args[1]), args[2:]

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = spp
scene.cycles.use_adaptive_sampling = False
scene.cycles.use_denoising = False
scene.view_settings.view_transform = "Standard"
scene.render.resolution_x = 8
scene.render.resolution_y = 8
scene.render.resolution_percentage = 100
scene.render.image_settings.file_format = "OPEN_EXR"
scene.render.image_settings.color_depth = "32"
scene.render.film_transparent = False

world = bpy.data.worlds.new("black")
world.use_nodes = True
world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
scene.world = world

bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, 0.0, 0.0))
slab = bpy.context.active_object
material = bpy.data.materials.new("slab")
material.use_nodes = True
nodes = material.node_tree.nodes
nodes.clear()
volume = nodes.new("ShaderNodeVolumePrincipled")
volume.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
volume.inputs["Absorption Color"].default_value = (0.0, 0.0, 0.0, 1.0)
volume.inputs["Density"].default_value = 1.0
volume.inputs["Blackbody Intensity"].default_value = 1.0
output = nodes.new("ShaderNodeOutputMaterial")
material.node_tree.links.new(volume.outputs["Volume"], output.inputs["Volume"])
slab.data.materials.append(material)

camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
camera.data.type = "ORTHO"
camera.data.ortho_scale = 0.5
camera.location = (0.0, 0.0, 3.0)  # looks along its local -z, down through the slab
scene.collection.objects.link(camera)
scene.camera = camera

for kelvin in temperatures:
    volume.inputs["Temperature"].default_value = float(kelvin)
    scene.render.filepath = f"{out_dir}/K{kelvin}.exr"
    bpy.ops.render.render(write_still=True)
