#!/usr/bin/env python3
"""Renders the room of make_blender_export.py with Cycles from Blender's own scene (not through glTF),
under the settings render_cycles.py uses (box filter of one pixel, no clamping or light threshold, all
bounce limits = --max-depth, Standard view, float EXR), with a black world: the lamps light it.

usage: <python with bpy 5.0> render_blender_scene.py --spp N --max-depth D --seed K --out OUT.exr
"""
import argparse, os, sys

import bpy

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import make_blender_export  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--spp", type=int, required=True)
ap.add_argument("--max-depth", type=int, required=True)
ap.add_argument("--seed", type=int, default=1)
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--out", required=True)
a = ap.parse_args()
scratch = os.path.join(os.path.dirname(os.path.abspath(a.out)), "blender-scratch")
make_blender_export.build_scene(scratch)
sc = bpy.context.scene
# A black world: a new world's node tree has a grey Background (0.05) that would light the room.
world = bpy.data.worlds.new("black")
world.use_nodes = True
for node in world.node_tree.nodes:
    if node.bl_idname == "ShaderNodeBackground":
        node.inputs["Color"].default_value = (0, 0, 0, 1)
        node.inputs["Strength"].default_value = 0.0
sc.world = world
r = sc.render
r.engine = "CYCLES"
r.film_transparent = False
r.threads_mode, r.threads = "FIXED", a.threads
c = sc.cycles
c.device = "CPU"
c.use_adaptive_sampling = False
c.use_denoising = False
c.seed, c.use_animated_seed = a.seed, False
c.pixel_filter_type, c.filter_width = "BOX", 1.0
c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
c.light_sampling_threshold = 0.0
c.max_bounces = c.diffuse_bounces = c.glossy_bounces = c.transmission_bounces = a.max_depth
c.volume_bounces = 0
c.samples = a.spp
vs = sc.view_settings
vs.view_transform, vs.look, vs.exposure, vs.gamma = "Standard", "None", 0.0, 1.0
im = r.image_settings
im.file_format, im.color_mode, im.color_depth, im.exr_codec = "OPEN_EXR", "RGB", "32", "ZIP"
r.use_file_extension = False
r.filepath = os.path.abspath(a.out)
bpy.ops.render.render(write_still=True)
