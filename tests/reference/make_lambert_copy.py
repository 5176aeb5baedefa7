#!/usr/bin/env python3
"""Writes a copy of a glTF scene whose every material is Lambert with its baseColorFactor, for comparing
envgrid with ../shared/tools/render_cycles.py --material diffuse on scenes this project did not write
(the Bitterli interiors of ../shared/scenes): textures, emission, transmission, vertex colours and alpha
are removed, metallic 0, roughness 1, KHR_materials_specular specularFactor 0, so both renderers see the
same Lambert scene. Geometry, normals (smooth shading), nodes and cameras are kept as they are; buffers
are copied beside the output (the loader keeps a scene's files inside its folder). python3 only.

usage: make_lambert_copy.py IN.gltf OUT_DIR   (writes OUT_DIR/<name>_lambert.gltf)
"""
import json, os, shutil, sys


def main():
    src, out = sys.argv[1], sys.argv[2]
    os.makedirs(out, exist_ok=True)
    scene = json.load(open(src))
    for b in scene.get("buffers", []):
        uri = b.get("uri", "")
        if uri and not uri.startswith("data:"):
            shutil.copy(os.path.join(os.path.dirname(src), uri), os.path.join(out, os.path.basename(uri)))
            b["uri"] = os.path.basename(uri)
    for m in scene.get("materials", []):
        colour = m.get("pbrMetallicRoughness", {}).get("baseColorFactor", [1, 1, 1, 1])
        name = m.get("name")
        m.clear()
        if name is not None:
            m["name"] = name
        m["pbrMetallicRoughness"] = {"baseColorFactor": colour[:3] + [1], "metallicFactor": 0, "roughnessFactor": 1}
        m["extensions"] = {"KHR_materials_specular": {"specularFactor": 0}}
    for mesh in scene.get("meshes", []):
        for p in mesh["primitives"]:
            for a in [k for k in p["attributes"] if k.startswith("COLOR_")]:
                del p["attributes"][a]
    for key in ("textures", "images", "samplers"):
        scene.pop(key, None)
    scene["extensionsUsed"] = ["KHR_materials_specular"] + [
        e for e in scene.get("extensionsUsed", []) if e in ("KHR_mesh_quantization", "KHR_lights_punctual")]
    scene["extensionsRequired"] = [e for e in scene.get("extensionsRequired", []) if e == "KHR_mesh_quantization"]
    if not scene["extensionsRequired"]:
        del scene["extensionsRequired"]
    name = os.path.splitext(os.path.basename(src))[0] + "_lambert.gltf"
    with open(os.path.join(out, name), "w") as f:
        json.dump(scene, f)
    print(os.path.join(out, name))


if __name__ == "__main__":
    main()
