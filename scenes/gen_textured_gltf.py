#!/usr/bin/env python3
"""Writes treeray's textured glTF 2.0 test model: meshes/tiles.gltf, its
buffer meshes/tiles.bin and its image meshes/tiles-checker.png (standard
library only; the same bytes on every run).

What it holds, so that one small file exercises every texture rule:
- a floor whose base-colour map is an external PNG (a side file), its
  texture coordinates running 0..3 with REPEAT, moved by
  KHR_texture_transform (offset, rotation and scale);
- a box whose map is a PNG in the buffer (a buffer view), with
  MIRRORED_REPEAT across u in -1..1 and CLAMP_TO_EDGE across v in
  -0.25..1.25;
- a panel whose emissive map is a PNG in a data URI, its base colour a
  plain factor;
- a ball with no texture (smooth normals, no TEXCOORD_0 read).
No camera and no lights: the scene file gives them.

Usage: gen_textured_gltf.py [--out-dir meshes]
"""
import argparse
import base64
import json
import math
import os
import struct
import zlib


def png(width, height, texel):
    """An 8-bit RGB PNG whose texel (x, y), row 0 at the top, is texel(x, y)."""
    raw = b"".join(b"\x00" + bytes(c for x in range(width) for c in texel(x, y))
                   for y in range(height))

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data +
                struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" +
            chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)) +
            chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def checker(x, y):
    # Two tones with a gradient across each tile, so that bilinear weights show.
    light = (x // 4 + y // 4) % 2 == 0
    g = 40 + 12 * (x % 4)
    return (230, 220 - g, 190) if light else (40 + g, 60, 90)


def label(x, y):
    # Quadrants of four colours and a dark border: where the wraps put them shows.
    if x == 0 or y == 0 or x == 15 or y == 15:
        return (20, 20, 20)
    return [(220, 60, 50), (60, 180, 70), (60, 90, 220), (240, 200, 40)][(x >= 8) + 2 * (y >= 8)]


def glow(x, y):
    return [(255, 160, 40), (40, 200, 255)][(x + y) % 2]


class Buffer:
    def __init__(self):
        self.data = bytearray()
        self.views = []
        self.accessors = []

    def view(self, payload):
        while len(self.data) % 4:
            self.data.append(0)
        self.views.append({"buffer": 0, "byteOffset": len(self.data), "byteLength": len(payload)})
        self.data += payload
        return len(self.views) - 1

    def floats(self, points, kind):
        n = {"VEC2": 2, "VEC3": 3}[kind]
        payload = b"".join(struct.pack("<%df" % n, *p) for p in points)
        fl = [struct.unpack("<%df" % n, struct.pack("<%df" % n, *p)) for p in points]
        self.accessors.append({
            "bufferView": self.view(payload), "componentType": 5126, "count": len(points),
            "type": kind, "min": [min(p[k] for p in fl) for k in range(n)],
            "max": [max(p[k] for p in fl) for k in range(n)]})
        return len(self.accessors) - 1

    def indices(self, idx):
        payload = struct.pack("<%dH" % len(idx), *idx)
        self.accessors.append({"bufferView": self.view(payload), "componentType": 5123,
                               "count": len(idx), "type": "SCALAR"})
        return len(self.accessors) - 1


def box_faces(lo, hi):
    """24 corners (4 per face, outward), their texture coordinates and 36 indices."""
    pos, uv, idx = [], [], []
    for axis in range(3):
        for side in (0, 1):
            u_axis, v_axis = [(1, 2), (2, 0), (0, 1)][axis]
            base = len(pos)
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis] = hi[axis] if side else lo[axis]
                p[u_axis] = hi[u_axis] if a else lo[u_axis]
                p[v_axis] = hi[v_axis] if b else lo[v_axis]
                pos.append(tuple(p))
                uv.append((-1.0 + 2.0 * a, 1.25 - 1.5 * b))
            # Outward winding: flip for the low side.
            quad = [0, 1, 2, 0, 2, 3] if side else [0, 2, 1, 0, 3, 2]
            idx += [base + q for q in quad]
    return pos, uv, idx


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out-dir", default=os.path.join(os.path.dirname(__file__), "meshes"))
    args = ap.parse_args()
    buf = Buffer()

    floor_pos = buf.floats([(-3, 0, -3), (3, 0, -3), (3, 0, 3), (-3, 0, 3)], "VEC3")
    floor_uv = buf.floats([(0, 0), (3, 0), (3, 3), (0, 3)], "VEC2")
    floor_idx = buf.indices([0, 2, 1, 0, 3, 2])

    bpos, buv, bidx = box_faces((-0.6, 0, -0.6), (0.6, 1.2, 0.6))
    box_pos = buf.floats(bpos, "VEC3")
    box_uv = buf.floats(buv, "VEC2")
    box_idx = buf.indices(bidx)

    panel_pos = buf.floats([(-1, 0.2, -2.5), (1, 0.2, -2.5), (1, 1.4, -2.5), (-1, 1.4, -2.5)],
                           "VEC3")
    panel_uv = buf.floats([(0, 1), (1, 1), (1, 0), (0, 0)], "VEC2")
    panel_idx = buf.indices([0, 1, 2, 0, 2, 3])

    # A ball with no map: its TEXCOORD_0 is not read.
    ball = []
    for i in range(13):
        for j in range(25):
            th, ph = math.pi * i / 12, 2 * math.pi * j / 24
            ball.append((math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph)))
    ball_idx = []
    for i in range(12):
        for j in range(24):
            a, b = i * 25 + j, (i + 1) * 25 + j
            ball_idx += [a, a + 1, b, a + 1, b + 1, b]
    ball_pos = buf.floats([(0.45 * x + 1.8, 0.45 * y + 0.45, 0.45 * z + 1.0) for x, y, z in ball],
                          "VEC3")
    ball_nrm = buf.floats(ball, "VEC3")
    ball_uv = buf.floats([(j / 24, i / 12) for i in range(13) for j in range(25)], "VEC2")
    ball_tris = buf.indices(ball_idx)

    label_view = buf.view(png(16, 16, label))
    glow_uri = "data:image/png;base64," + base64.b64encode(png(4, 4, glow)).decode()

    gltf = {
        "asset": {"version": "2.0", "generator": "treeray scenes/gen_textured_gltf.py"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2, 3]}],
        "nodes": [
            {"name": "floor", "mesh": 0},
            {"name": "box", "mesh": 1, "translation": [-0.9, 0, 0.2],
             "rotation": [0, 0.2588190, 0, 0.9659258]},
            {"name": "panel", "mesh": 2},
            {"name": "ball", "mesh": 3},
        ],
        "meshes": [
            {"name": "floor", "primitives": [{"attributes": {"POSITION": floor_pos,
                                                              "TEXCOORD_0": floor_uv},
                                               "indices": floor_idx, "material": 0}]},
            {"name": "box", "primitives": [{"attributes": {"POSITION": box_pos,
                                                            "TEXCOORD_0": box_uv},
                                             "indices": box_idx, "material": 1}]},
            {"name": "panel", "primitives": [{"attributes": {"POSITION": panel_pos,
                                                              "TEXCOORD_0": panel_uv},
                                               "indices": panel_idx, "material": 2}]},
            {"name": "ball", "primitives": [{"attributes": {"POSITION": ball_pos,
                                                             "NORMAL": ball_nrm,
                                                             "TEXCOORD_0": ball_uv},
                                              "indices": ball_tris, "material": 3}]},
        ],
        "extensionsUsed": ["KHR_texture_transform"],
        "materials": [
            {"name": "tiles", "pbrMetallicRoughness": {
                "baseColorTexture": {"index": 0, "extensions": {"KHR_texture_transform": {
                    "offset": [0.125, -0.25], "rotation": 0.3, "scale": [1.25, 0.75]}}},
                "metallicFactor": 0, "roughnessFactor": 0.9}},
            {"name": "label", "pbrMetallicRoughness": {
                "baseColorTexture": {"index": 1}, "baseColorFactor": [1, 1, 1, 1],
                "metallicFactor": 0.3, "roughnessFactor": 0.3}},
            {"name": "glow", "pbrMetallicRoughness": {
                "baseColorFactor": [0.1, 0.1, 0.1, 1], "metallicFactor": 0,
                "roughnessFactor": 1},
             "emissiveFactor": [1, 1, 1], "emissiveTexture": {"index": 2}},
            {"name": "plain", "pbrMetallicRoughness": {
                "baseColorFactor": [0.8, 0.8, 0.85, 1], "metallicFactor": 1,
                "roughnessFactor": 0.1}},
        ],
        "textures": [{"source": 0, "sampler": 0}, {"source": 1, "sampler": 1},
                     {"source": 2, "sampler": 2}],
        "samplers": [{"wrapS": 10497, "wrapT": 10497, "magFilter": 9729},
                     {"wrapS": 33648, "wrapT": 33071},
                     {"wrapS": 33071, "wrapT": 33071}],
        "images": [{"uri": "tiles-checker.png"},
                   {"bufferView": label_view, "mimeType": "image/png"},
                   {"uri": glow_uri}],
        "accessors": buf.accessors,
        "bufferViews": buf.views,
        "buffers": [{"byteLength": len(buf.data), "uri": "tiles.bin"}],
    }
    os.makedirs(args.out_dir, exist_ok=True)
    with open(os.path.join(args.out_dir, "tiles-checker.png"), "wb") as f:
        f.write(png(16, 16, checker))
    with open(os.path.join(args.out_dir, "tiles.bin"), "wb") as f:
        f.write(bytes(buf.data))
    with open(os.path.join(args.out_dir, "tiles.gltf"), "w") as f:
        json.dump(gltf, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
