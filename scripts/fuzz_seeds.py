#!/usr/bin/python3
"""Writes the seed corpus of one fuzz target into a directory (called by scripts/fuzz).

Usage: fuzz_seeds.py TARGET OUT_DIR REPO_ROOT MODELS_DIR [MAX_BYTES]

Seeds are read at run time and never committed: the project's generated files (tests/data/*.svo,
the committed regression inputs under tests/data/fuzz/TARGET/), small meshes written here, and
Debian's assimp-testmodels (MODELS_DIR, files up to MAX_BYTES, default 256 KiB). Input formats
are those of the targets (tests/fuzz/): the mesh target takes a selector byte (0 obj, 1 ply,
2 off, 3 stl) before the file; the import targets take companion files after the main file,
each after a line "--svo-fuzz-file NAME" (tests/fuzz/fuzz_scratch.h).
"""
import base64
import json
import os
import re
import struct
import sys

SEPARATOR = b"\n--svo-fuzz-file "
PLAIN = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}$")
MESH_SELECTOR = {".obj": 0, ".ply": 1, ".off": 2, ".stl": 3}


def plain(name):
    return bool(PLAIN.match(name)) and ".." not in name


def with_companions(main, companions):
    out = main
    for name, data in companions:
        out += SEPARATOR + name.encode() + b"\n" + data
    return out


def small_meshes():
    """One triangle pair in every format and variant the mesh importer reads."""
    quad = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0.5)]
    faces = [(0, 1, 2), (0, 2, 3)]
    obj = "mtllib quad.mtl\nusemtl red\n" + "".join("v %g %g %g 0.5 0.25 1\n" % v for v in quad)
    obj += "vn 0 0 1\n" + "".join("f %d//1 %d//1 %d//1\n" % tuple(i + 1 for i in f) for f in faces)
    mtl = b"newmtl red\nKd 1 0 0\n"
    ply_head = ("ply\nformat %s 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
                "element face 2\nproperty list uchar int vertex_indices\nend_header\n")
    ply_ascii = ply_head % "ascii" + "".join("%g %g %g 255 128 0\n" % v for v in quad)
    ply_ascii += "".join("3 %d %d %d\n" % f for f in faces)
    ply_bin = (ply_head % "binary_little_endian").encode()
    ply_bin += b"".join(struct.pack("<3f3B", *v, 255, 128, 0) for v in quad)
    ply_bin += b"".join(struct.pack("<B3i", 3, *f) for f in faces)
    off = "COFF\n4 2 0\n" + "".join("%g %g %g 255 0 0 255\n" % v for v in quad)
    off += "".join("3 %d %d %d\n" % f for f in faces)
    stl_ascii = "solid q\n"
    stl_bin = b"\0" * 80 + struct.pack("<I", len(faces))
    for f in faces:
        stl_ascii += "facet normal 0 0 1\nouter loop\n" + "".join("vertex %g %g %g\n" % quad[i] for i in f)
        stl_ascii += "endloop\nendfacet\n"
        stl_bin += struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *quad[i]) for i in f) + b"\0\0"
    stl_ascii += "endsolid q\n"
    return {
        "quad_obj": bytes([0]) + with_companions(obj.encode(), [("quad.mtl", mtl)]),
        "quad_ply_ascii": bytes([1]) + ply_ascii.encode(),
        "quad_ply_binary": bytes([1]) + ply_bin,
        "quad_off": bytes([2]) + off.encode(),
        "quad_stl_ascii": bytes([3]) + stl_ascii.encode(),
        "quad_stl_binary": bytes([3]) + stl_bin,
    }


def small_gltf():
    """A quad as .gltf with a data-URI buffer, with an external buffer, and as .glb."""
    pos = struct.pack("<12f", 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0.5)
    idx = struct.pack("<6H", 0, 1, 2, 0, 2, 3)
    buf = pos + idx

    def doc(uri):
        d = {
            "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
            "nodes": [{"mesh": 0, "translation": [1, 2, 3]}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
            "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 0.5, 0.25, 1]}}],
            "buffers": [{"byteLength": len(buf)}],
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                            {"buffer": 0, "byteOffset": 48, "byteLength": 12}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                           "min": [0, 0, 0], "max": [1, 1, 0.5]},
                          {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}],
        }
        if uri is not None:
            d["buffers"][0]["uri"] = uri
        return json.dumps(d).encode()

    data_uri = "data:application/octet-stream;base64," + base64.b64encode(buf).decode()
    js = doc(None)
    js += b" " * (-len(js) % 4)
    b = buf + b"\0" * (-len(buf) % 4)
    glb = struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(js) + 8 + len(b))
    glb += struct.pack("<I4s", len(js), b"JSON") + js + struct.pack("<I4s", len(b), b"BIN\0") + b
    return {
        "quad_data_uri_gltf": doc(data_uri),
        "quad_external_gltf": with_companions(doc("quad.bin"), [("quad.bin", buf)]),
        "quad_glb": glb,
    }


def files(root, exts, max_bytes, recursive):
    if not os.path.isdir(root):
        return
    walker = os.walk(root) if recursive else [(root, [], os.listdir(root))]
    for d, _, names in walker:
        for n in sorted(names):
            p = os.path.join(d, n)
            if os.path.isfile(p) and os.path.splitext(n)[1].lower() in exts and os.path.getsize(p) <= max_bytes:
                yield p


def gltf_seed(path, max_bytes):
    data = open(path, "rb").read()
    if path.lower().endswith(".glb"):
        return data
    try:
        doc = json.loads(data)
    except ValueError:
        return data
    companions = []
    for key in ("buffers", "images"):
        for item in doc.get(key, []) if isinstance(doc, dict) else []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and plain(uri):
                p = os.path.join(os.path.dirname(path), uri)
                if os.path.isfile(p) and os.path.getsize(p) <= max_bytes:
                    companions.append((uri, open(p, "rb").read()))
    out = with_companions(data, companions)
    return out if len(out) <= max_bytes else data


def mesh_seed(path):
    data = open(path, "rb").read()
    ext = os.path.splitext(path)[1].lower()
    companions = []
    if ext == ".obj":
        for m in re.finditer(rb"^mtllib[ \t]+(.+?)[ \t\r]*$", data, re.M):
            name = m.group(1).decode("latin-1")
            p = os.path.join(os.path.dirname(path), name)
            if plain(name) and os.path.isfile(p):
                companions.append((name, open(p, "rb").read()))
    return bytes([MESH_SELECTOR[ext]]) + with_companions(data, companions)


def main():
    target, out, repo, models = sys.argv[1:5]
    max_bytes = int(sys.argv[5]) if len(sys.argv) > 5 else 256 * 1024
    os.makedirs(out, exist_ok=True)
    seeds = {}
    if target == "fuzz_svo_reader":
        for p in files(os.path.join(repo, "tests", "data"), {".svo"}, max_bytes, False):
            seeds[os.path.basename(p)] = open(p, "rb").read()
    elif target == "fuzz_import_gltf":
        seeds.update(small_gltf())
        for p in files(os.path.join(models, "glTF2"), {".gltf", ".glb"}, max_bytes, True):
            seeds[os.path.relpath(p, models).replace("/", "_")] = gltf_seed(p, max_bytes)
    elif target == "fuzz_import_mesh":
        seeds.update(small_meshes())
        for fmt in ("OBJ", "PLY", "OFF", "STL"):
            for p in files(os.path.join(models, fmt), set(MESH_SELECTOR), max_bytes, False):
                seeds[os.path.relpath(p, models).replace("/", "_")] = mesh_seed(p)
    regress = os.path.join(repo, "tests", "data", "fuzz", target)
    if os.path.isdir(regress):
        for n in sorted(os.listdir(regress)):
            seeds["regression_" + n] = open(os.path.join(regress, n), "rb").read()
    for name, data in seeds.items():
        with open(os.path.join(out, name), "wb") as f:
            f.write(data)
    print("%s: %d seeds" % (target, len(seeds)))


if __name__ == "__main__":
    main()
