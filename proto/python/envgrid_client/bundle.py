"""A scene's files as the server takes them: the .gltf / .glb and every file it references (buffers,
images), each named by its path relative to the scene's folder and by its SHA-256."""
import hashlib
import json
import os
import struct
import urllib.parse
from typing import Dict, List


class BundleError(ValueError):
    """A scene whose files cannot be gathered (missing, outside its folder, not glTF); names the file."""


def sha256_file(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _gltf_json(path: str) -> dict:
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise BundleError("%s: cannot read the scene (%s)" % (path, e.strerror)) from None
    try:
        if path.lower().endswith(".glb"):
            magic, _, _ = struct.unpack_from("<4sII", data, 0)
            length, kind = struct.unpack_from("<I4s", data, 12)
            if magic != b"glTF" or kind != b"JSON":
                raise BundleError("%s: not a binary glTF (no glTF header and JSON chunk)" % path)
            return json.loads(data[20:20 + length])
        return json.loads(data)
    except (struct.error, ValueError, UnicodeDecodeError) as e:
        if isinstance(e, BundleError):
            raise
        raise BundleError("%s: not valid glTF JSON (%s)" % (path, e)) from None


def referenced_files(scene_path: str) -> List[str]:
    """The files a glTF references (data: URIs excluded), relative to its folder, in order, once each."""
    doc = _gltf_json(scene_path)
    out: List[str] = []
    for kind in ("buffers", "images"):
        for i, entry in enumerate(doc.get(kind) or []):
            uri = entry.get("uri") if isinstance(entry, dict) else None
            if not uri or uri.startswith("data:"):
                continue
            rel = os.path.normpath(urllib.parse.unquote(uri))
            if os.path.isabs(rel) or rel.split(os.sep)[0] == "..":
                raise BundleError("%s: %s[%d].uri %r leaves the scene's folder" % (scene_path, kind, i, uri))
            rel = rel.replace(os.sep, "/")
            if rel not in out:
                out.append(rel)
    return out


def scene_bundle(scene_path: str) -> Dict[str, str]:
    """{path inside the bundle: local file path}: the scene first, then what it references."""
    folder = os.path.dirname(os.path.abspath(scene_path))
    files = {os.path.basename(scene_path): os.path.abspath(scene_path)}
    for rel in referenced_files(scene_path):
        local = os.path.join(folder, rel)
        if not os.path.isfile(local):
            raise BundleError("%s: references %s, which does not exist (%s)" % (scene_path, rel, local))
        files[rel] = local
    return files
