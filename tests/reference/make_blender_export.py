#!/usr/bin/env python3
"""Builds a small room in Blender (bpy) and exports it with Blender's own glTF exporter, as an artist's
file would be: a floor with an image texture through a Mapping node (scaled and rotated: the exporter
writes KHR_texture_transform), a smooth-shaded sphere, walls, a point lamp, a spot and a sun (the
exporter writes KHR_lights_punctual in its default Standard units), a camera. Materials are Principled
BSDFs with roughness 1, metallic 0 and Specular IOR Level 0, which Cycles renders as Lambert and the
exporter writes with KHR_materials_specular specularFactor 0. Lamps get radius 0 (and the sun angle 0):
glTF lamps are points.

usage: <python with bpy 5.0> make_blender_export.py OUT_DIR
writes OUT_DIR/blender_room.gltf (+ .bin, checker.png) and blender_room_quantized.gltf (+ .bin: the same
scene through the exporter's gltfpack option, KHR_mesh_quantization; needs Debian's gltfpack), sized 96 x 72 (BL_W, BL_H override); render_blender_scene.py renders the same scene
with Cycles from Blender's own data (not through the glTF).
"""
import math, os, shutil, sys, tempfile

import bpy


def principled(name, color, image=None, mapping=None):
    m = bpy.data.materials.new(name)
    m.use_nodes = True
    nt = m.node_tree
    p = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
    p.inputs["Base Color"].default_value = (*color, 1)
    p.inputs["Roughness"].default_value = 1.0
    p.inputs["Metallic"].default_value = 0.0
    p.inputs["Specular IOR Level"].default_value = 0.0
    if image is not None:
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.image = image
        tc = nt.nodes.new("ShaderNodeTexCoord")
        mp = nt.nodes.new("ShaderNodeMapping")
        mp.inputs["Scale"].default_value = mapping["scale"]
        mp.inputs["Rotation"].default_value = (0, 0, mapping["rotation"])
        mp.inputs["Location"].default_value = mapping["location"]
        nt.links.new(tc.outputs["UV"], mp.inputs["Vector"])
        nt.links.new(mp.outputs["Vector"], tex.inputs["Vector"])
        nt.links.new(tex.outputs["Color"], p.inputs["Base Color"])
    return m


def build_scene(out):
    """The room, in a fresh Blender scene (also used by render_blender_scene.py); `out` gets checker.png."""
    os.makedirs(out, exist_ok=True)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    # A 16 x 16 two-tone checker, saved as a PNG beside the export.
    n = 16
    img = bpy.data.images.new("checker", n, n, alpha=False)
    px = []
    for y in range(n):
        for x in range(n):
            c = (0.8, 0.75, 0.6) if (x // 4 + y // 4) % 2 == 0 else (0.15, 0.2, 0.35)
            px += [*c, 1.0]
    img.pixels = px
    img.filepath_raw = os.path.join(out, "checker.png")
    img.file_format = "PNG"
    img.save()

    floor_mat = principled("floor", (1, 1, 1), img, {"scale": (3, 3, 1), "rotation": math.radians(30),
                                                      "location": (0.1, 0.2, 0)})
    wall_mat = principled("wall", (0.7, 0.7, 0.7))
    ball_mat = principled("ball", (0.7, 0.3, 0.2))
    # Floor (Blender's Z up; the exporter converts to glTF's Y up).
    bpy.ops.mesh.primitive_plane_add(size=8, location=(0, 0, 0))
    bpy.context.object.data.materials.append(floor_mat)
    for loc, rot in (((0, 4, 2), (math.radians(90), 0, 0)), ((-4, 0, 2), (0, math.radians(90), 0))):
        bpy.ops.mesh.primitive_plane_add(size=8, location=loc, rotation=rot)
        bpy.context.object.data.materials.append(wall_mat)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, radius=0.8, location=(0.5, 0.5, 0.8))
    bpy.ops.object.shade_smooth()
    bpy.context.object.data.materials.append(ball_mat)
    # Lamps.
    bpy.ops.object.light_add(type="POINT", location=(-1.5, 1.0, 2.5))
    bpy.context.object.data.energy = 300
    bpy.context.object.data.color = (1.0, 0.85, 0.7)
    bpy.ops.object.light_add(type="SPOT", location=(2.5, -1.0, 3.0), rotation=(math.radians(35), math.radians(30), 0))
    bpy.context.object.data.energy = 800
    bpy.context.object.data.spot_size = math.radians(50)
    bpy.context.object.data.spot_blend = 0.3
    bpy.ops.object.light_add(type="SUN", rotation=(math.radians(55), 0, math.radians(-40)))
    bpy.context.object.data.energy = 2.0
    for light in bpy.data.lights:
        light.shadow_soft_size = 0.0
        if light.type == "SUN":
            light.angle = 0.0
    bpy.ops.object.camera_add(location=(3.5, -4.5, 2.6), rotation=(math.radians(68), 0, math.radians(38)))
    bpy.context.object.data.sensor_fit = "VERTICAL"
    bpy.context.object.data.angle_y = math.radians(50)
    bpy.context.scene.camera = bpy.context.object
    sc = bpy.context.scene
    sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = int(os.environ.get("BL_W", 96)), int(os.environ.get("BL_H", 72)), 100


def main():
    out = os.path.abspath(sys.argv[1])
    build_scene(out)
    bpy.ops.export_scene.gltf(filepath=os.path.join(out, "blender_room.gltf"), export_format="GLTF_SEPARATE",
                              export_lights=True, export_cameras=True, export_apply=True)
    # The same scene through the exporter's gltfpack post-process (Debian's gltfpack, the exporter's
    # defaults: positions 14 bits, texture coordinates 12, normals 8): KHR_mesh_quantization, normalized integer
    # attributes with the dequantisation in node transforms and KHR_texture_transform.
    gltfpack = shutil.which("gltfpack")
    if gltfpack is None:
        sys.exit("gltfpack not found (apt-get install gltfpack): blender_room_quantized.gltf not written")
    bpy.context.preferences.addons["io_scene_gltf2"].preferences.gltfpack_path_ui = gltfpack
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copy(os.path.join(out, "checker.png"), tmp)
        bpy.ops.export_scene.gltf(filepath=os.path.join(tmp, "blender_room_quantized.gltf"),
                                  export_format="GLTF_SEPARATE", export_lights=True, export_cameras=True,
                                  export_apply=True, export_use_gltfpack=True,
                                  export_gltfpack_noq=False,  # the exporter's default: no quantisation
                                  export_gltfpack_vpi="Normalized",  # -vpn: gltfpack 0.18 has no -vpi
                                  export_gltfpack_tc=False)  # no BasisU in Debian's build: PNG kept
        packed = os.path.join(tmp, "gltfpacked")
        for name in os.listdir(packed):
            print("gltfpack wrote", name)
            if name.endswith(".gltf") or name.endswith(".bin"):
                shutil.copy(os.path.join(packed, name), out)


if __name__ == "__main__":
    main()
