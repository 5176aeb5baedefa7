#!/usr/bin/env python3
"""Writes the fuzzers' seed corpus (tests/fuzz/corpus/<target>/): one small valid input per format."""
import base64, hashlib, json, os, struct

here = os.path.dirname(os.path.abspath(__file__))


def put(target, name, data):
    d = os.path.join(here, "corpus", target)
    os.makedirs(d, exist_ok=True)
    open(os.path.join(d, name), "wb").write(data)


# Light-grid blob (proto/lightgrid_blob.md): 1x1 cells, 2x1 tiles.
payload = b"\x01" + struct.pack("<2I", 3, 7)  # the cell's mode (learned), then its CDF row
h = bytearray(288)
h[0:8] = b"ENVGRIDB"
struct.pack_into("<3I", h, 8, 7, 288, 1)  # format version 7
struct.pack_into("<9I", h, 20, 1, 2, 1, 4, 2, 8, 8, 0, 0)
struct.pack_into("<Q", h, 48, 100)
struct.pack_into("<II", h, 56, 1, 2)
struct.pack_into("<Q3d", h, 64, 0, 0.5, 0.3, 0.0)
for off in (96, 128, 160):
    h[off:off + 32] = hashlib.sha256(bytes([off])).digest()
struct.pack_into("<2d", h, 232, 0.25, 100.0)  # neighbour pooling
struct.pack_into("<Q", h, 192, len(payload))
h[200:232] = hashlib.sha256(payload).digest()
put("grid_blob", "valid.blob", bytes(h) + payload)

# The same frame with gi = lightcache: the payload ends with a light-cache section of two entries.
cache = bytearray(88)
cache[0:8] = b"ENVGLCS1"
struct.pack_into("<dQ", cache, 8, 12.5, 1 << 40)
struct.pack_into("<5f", cache, 24, 0.0, 1.0, 4.0, 0.0231, 1.0 / 1048576)
struct.pack_into("<3fII", cache, 44, 0.02, 0.4, 1.0, 5, 1)
struct.pack_into("<3Q", cache, 64, 12, 0, 2)
for key in ((0, 0, -3), (1, 0, -3)):  # level -4, normal +y, side 0; strictly increasing keys
    entry = struct.pack("<3ihBB", key[0], key[1], key[2], -4, 2, 0) + struct.pack("<9Q", *range(1, 10)) + struct.pack("<Q", 6)
    cache += entry
lc_payload = payload + bytes(cache)
hc = bytearray(h)
struct.pack_into("<If", hc, 248, 1, 0.02)
struct.pack_into("<Q", hc, 192, len(lc_payload))
hc[200:232] = hashlib.sha256(lc_payload).digest()
put("grid_blob", "lightcache.blob", bytes(hc) + lc_payload)

# The same frame asked with gi = auto, whose prepass kept the cache: the gi field's auto bit and the
# choice's three measures (0.76 expected answers per sample >= 0.4: lightcache).
ha = bytearray(hc)
struct.pack_into("<I", ha, 248, 0x101)
struct.pack_into("<3d", ha, 256, 0.9, 0.85, 0.76)
put("grid_blob", "auto.blob", bytes(ha) + lc_payload)

# Learning part (proto/learn_part.md) of the frame that blob was learned for: paths [0, 13) of 100. Its
# provenance digest is that of the blob header with the payload fields zeroed; the fuzz target expects it.
prov = bytearray(h)
prov[192:232] = bytes(40)
# Format 3: the 13 paths' pixel estimates (float RGB, 156 bytes, their size at 176) end the payload.
radiance = struct.pack("<39f", *[0.25 * (i % 5) for i in range(39)])
part_payload = struct.pack("<IQ", 0, 5) + struct.pack("<IQIQ", 0, 123, 1, 456) + radiance
lp = bytearray(192)
lp[0:8] = b"ENVGLRNP"
struct.pack_into("<4I", lp, 8, 3, 192, 1, 2)  # format version 3 (no light-cache bytes at 168)
struct.pack_into("<Q", lp, 176, len(radiance))
struct.pack_into("<9Q", lp, 24, 100, 0, 13, 7, 6, 13, 0, 1, 2)  # paths [0, 13): learning round 0 of 100 paths
struct.pack_into("<d", lp, 96, 0.125)
lp[104:136] = hashlib.sha256(bytes(prov)).digest()
lp[136:168] = hashlib.sha256(part_payload).digest()
put("learn_part", "valid.part", bytes(lp) + part_payload)

# Tile result (proto/tile_result.md, format 2): a 2x1 rectangle of a 4x4 frame at 16 spp; its colour,
# its sample counts, its variances.
t = bytearray(64)
t[0:8] = b"ENVGTILE"
struct.pack_into("<II4i4IQ", t, 8, 2, 64, 1, 2, 3, 3, 4, 4, 16, 8, 5)
put("tile_result", "valid.tile",
    bytes(t) + struct.pack("<8f", *[0.5] * 8) + struct.pack("<2f", 16, 9) + struct.pack("<6f", *[0.01] * 6))

# Job request (proto/openapi.yaml, JobRequest).
job = {"scene": {"main": "room.gltf", "files": {"room.gltf": "a" * 64, "room.bin": "b" * 64}}, "env": "c" * 64,
       "width": 64, "height": 48, "spp": 4, "sampler": "adaptive", "tiles": "32x16", "grid": "100x50",
       "look_from": [0, 1, 2], "look_at": [0, 0, 0], "learn_mix": 0.3}
put("job_request", "valid.json", json.dumps(job).encode())

# glTF: one indexed quad with an embedded buffer, a material and a camera.
pos = struct.pack("<12f", -1, -1, 0, 1, -1, 0, 1, 1, 0, -1, 1, 0)
idx = struct.pack("<6H", 0, 1, 2, 0, 2, 3)
buf = pos + idx
gltf = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0, "translation": [0, 0, -3]}, {"camera": 0}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1], "metallicFactor": 0}}],
        "buffers": [{"byteLength": len(buf), "uri": "data:application/octet-stream;base64," + base64.b64encode(buf).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 12}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-1, -1, 0], "max": [1, 1, 0]},
                      {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}]}
put("gltf", "quad.gltf", json.dumps(gltf).encode())
# The same as a .glb (JSON chunk without the uri, BIN chunk with the buffer).
g2 = json.loads(json.dumps(gltf))
del g2["buffers"][0]["uri"]
js = json.dumps(g2).encode()
js += b" " * (-len(js) % 4)
binc = buf + b"\0" * (-len(buf) % 4)
glb = b"glTF" + struct.pack("<II", 2, 12 + 8 + len(js) + 8 + len(binc)) + struct.pack("<I", len(js)) + b"JSON" + js + \
      struct.pack("<I", len(binc)) + b"BIN\0" + binc
put("gltf", "quad.glb", glb)
# The same quad with what exported scenes add: quantised and sparse attributes, two uv sets, vertex
# colours, a texture with KHR_texture_transform, and an extension the render leaves out.
png = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==")
uv0 = struct.pack("<8H", 0, 65535, 65535, 65535, 65535, 0, 0, 0)
uv1 = struct.pack("<8f", 1, 1, 0, 1, 0, 0, 1, 0)
col = struct.pack("<16B", *([255, 128, 64, 255] * 4))
sp_idx = struct.pack("<2B", 1, 3) + b"\0\0"
sp_val = struct.pack("<6f", 0, 0, 1, 0, 0, 1)
fbuf = pos + idx + uv0 + uv1 + col + sp_idx + sp_val
offs = [0, 48, 60, 76, 108, 124, 128]
lens = [48, 12, 16, 32, 16, 2, 24]
feat = json.loads(json.dumps(gltf))
feat["extensionsUsed"] = ["KHR_texture_transform", "KHR_mesh_quantization", "KHR_materials_sheen"]
feat["buffers"] = [{"byteLength": len(fbuf), "uri": "data:application/octet-stream;base64," + base64.b64encode(fbuf).decode()}]
feat["bufferViews"] = [{"buffer": 0, "byteOffset": o, "byteLength": n} for o, n in zip(offs, lens)]
feat["accessors"] += [{"bufferView": 2, "componentType": 5123, "normalized": True, "count": 4, "type": "VEC2"},
                      {"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC2"},
                      {"bufferView": 4, "componentType": 5121, "normalized": True, "count": 4, "type": "VEC4"},
                      {"componentType": 5126, "count": 4, "type": "VEC3",
                       "sparse": {"count": 2, "indices": {"bufferView": 5, "componentType": 5121}, "values": {"bufferView": 6}}}]
feat["meshes"][0]["primitives"][0]["attributes"].update({"TEXCOORD_0": 2, "TEXCOORD_1": 3, "COLOR_0": 4, "NORMAL": 5})
feat["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(png).decode()}]
feat["samplers"] = [{"wrapS": 33648, "wrapT": 33071, "magFilter": 9729}]
feat["textures"] = [{"source": 0, "sampler": 0}]
feat["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {
    "index": 0, "extensions": {"KHR_texture_transform": {"offset": [0.5, 0], "rotation": 0.3, "scale": [2, 2], "texCoord": 1}}}
feat["materials"][0]["extensions"] = {"KHR_materials_sheen": {"sheenColorFactor": [1, 1, 1]}}
put("gltf", "quad_features.gltf", json.dumps(feat).encode())
