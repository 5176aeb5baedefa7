#!/usr/bin/env python3
"""Runs ../shared/tools/render_cycles.py with the glTF lamps made punctual after import: Blender's importer
gives a point or spot lamp its default 0.25 m radius and a sun its default 0.526 degree angle, envgrid's
lamps are points (the spec's), so for comparing the two every imported lamp gets radius 0 and angle 0.
Everything else (units: the importer's Standard mode) is left as the importer sets it.

usage: render_cycles_punctual.py TOOLS_DIR [render_cycles.py arguments]
"""
import os, runpy, sys

import bpy


class _Import:
    def __init__(self, ops):
        self._ops = ops

    def gltf(self, **kw):
        result = self._ops.import_scene.gltf(**kw)
        for light in bpy.data.lights:
            light.shadow_soft_size = 0.0
            if light.type == "SUN":
                light.angle = 0.0
        return result


class _Ops:
    def __init__(self, ops):
        self._ops = ops
        self.import_scene = _Import(ops)

    def __getattr__(self, name):
        return getattr(self._ops, name)


tools = sys.argv[1]
sys.argv = [os.path.join(tools, "render_cycles.py")] + sys.argv[2:]
sys.path.insert(0, tools)
bpy.ops = _Ops(bpy.ops)
runpy.run_path(sys.argv[0], run_name="__main__")
