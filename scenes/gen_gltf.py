#!/usr/bin/env python3
"""Writes treeray's own glTF 2.0 test model: meshes/shelf.gltf and its buffer
meshes/shelf.bin (standard library only; the same bytes on every run).

What it holds, so that one small file exercises what the model loader reads:
- a ground quad (indexed triangles, flat: no normals);
- an icosphere with smooth normals, named by three nodes under a parent
  that is rotated and translated (instancing by mesh reuse, node transforms
  composed, TRS and matrix forms, a mirrored instance with a negative scale);
- a ribbon as a triangle strip and a disc as a triangle fan, non-indexed;
- materials: rough diffuse, smooth metal, glass (KHR_materials_transmission,
  KHR_materials_ior), emissive (KHR_materials_emissive_strength), and one
  primitive with no material (glTF's default);
- a perspective camera on a node under a transformed parent;
- KHR_lights_punctual: a point and a directional light.

Usage: gen_gltf.py [--out-dir meshes]
"""
import argparse
import json
import math
import os
import struct


def icosphere(subdivisions):
    t = (1 + math.sqrt(5)) / 2
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
             (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    verts = [tuple(c / math.sqrt(sum(x * x for x in v)) for c in v) for v in verts]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(subdivisions):
        cache = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = [(verts[a][k] + verts[b][k]) / 2 for k in range(3)]
                n = math.sqrt(sum(x * x for x in m))
                verts.append(tuple(x / n for x in m))
                cache[key] = len(verts) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return verts, faces


def rotation_to(d):
    """The unit quaternion [x, y, z, w] that turns a node's -z (where a glTF
    light shines) to direction d."""
    n = math.sqrt(sum(c * c for c in d))
    d = [c / n for c in d]
    axis = (d[1], -d[0], 0.0)  # (0, 0, -1) x d
    s = math.sqrt(sum(c * c for c in axis))
    angle = math.acos(max(-1.0, min(1.0, -d[2])))
    return [axis[0] / s * math.sin(angle / 2), axis[1] / s * math.sin(angle / 2), 0.0,
            math.cos(angle / 2)]


class Buffer:
    def __init__(self):
        self.data = bytearray()
        self.views = []
        self.accessors = []

    def _view(self, payload):
        while len(self.data) % 4:
            self.data.append(0)
        self.views.append({"buffer": 0, "byteOffset": len(self.data), "byteLength": len(payload)})
        self.data += payload
        return len(self.views) - 1

    def vec3(self, points):
        payload = b"".join(struct.pack("<3f", *p) for p in points)
        # min/max of the float values, as the spec requires for POSITION.
        fl = [struct.unpack("<3f", struct.pack("<3f", *p)) for p in points]
        self.accessors.append({
            "bufferView": self._view(payload), "componentType": 5126, "count": len(points),
            "type": "VEC3", "min": [min(p[k] for p in fl) for k in range(3)],
            "max": [max(p[k] for p in fl) for k in range(3)]})
        return len(self.accessors) - 1

    def indices(self, idx):
        payload = struct.pack("<%dH" % len(idx), *idx)
        self.accessors.append({"bufferView": self._view(payload), "componentType": 5123,
                               "count": len(idx), "type": "SCALAR"})
        return len(self.accessors) - 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out-dir", default=os.path.join(os.path.dirname(__file__), "meshes"))
    args = ap.parse_args()
    buf = Buffer()

    ground_pos = buf.vec3([(-4, 0, -4), (4, 0, -4), (4, 0, 4), (-4, 0, 4)])
    ground_idx = buf.indices([0, 2, 1, 0, 3, 2])

    verts, faces = icosphere(2)
    ball_pos = buf.vec3([tuple(0.5 * c for c in v) for v in verts])
    ball_nrm = buf.vec3(verts)
    ball_idx = buf.indices([i for f in faces for i in f])

    # A ribbon: a strip of 10 triangles rising in an arc.
    strip = []
    for i in range(6):
        a = math.pi * i / 5
        strip += [(math.cos(a) * 1.2, 0.2 + 0.6 * math.sin(a), -1.8),
                  (math.cos(a) * 1.2, 0.2 + 0.6 * math.sin(a), -1.4)]
    ribbon_pos = buf.vec3(strip)
    # A disc: a fan of 12 triangles about its centre, facing up.
    fan = [(2.5, 0.01, 1.5)] + [(2.5 + 0.6 * math.cos(-2 * math.pi * i / 12), 0.01,
                                 1.5 + 0.6 * math.sin(-2 * math.pi * i / 12)) for i in range(13)]
    disc_pos = buf.vec3(fan)

    gltf = {
        "asset": {"version": "2.0", "generator": "treeray scenes/gen_gltf.py"},
        "extensionsUsed": ["KHR_lights_punctual", "KHR_materials_transmission",
                           "KHR_materials_ior", "KHR_materials_emissive_strength"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1, 0.9, 0.8], "intensity": 15},
            {"type": "directional", "color": [0.6, 0.7, 1], "intensity": 0.8}]}},
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 5, 6, 7, 8]}],
        "nodes": [
            {"name": "ground", "mesh": 0},
            {"name": "balls", "translation": [0, 0.5, 0], "rotation": [0, 0.3826834, 0, 0.9238795],
             "children": [2, 3, 4]},
            {"name": "metal ball", "mesh": 1, "translation": [-1.2, 0, 0]},
            {"name": "glass ball", "mesh": 2, "translation": [0, 0, 0]},
            {"name": "mirrored ball", "mesh": 1,
             "matrix": [-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 1.2, 0, 0, 1]},
            {"name": "ribbon", "mesh": 3},
            {"name": "rig", "translation": [0, 1.5, 0],
             "children": [9]},
            {"name": "lamp", "translation": [2, 4, 3],
             "extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"name": "sun", "rotation": rotation_to((-0.4, -1, -0.6)),
             "extensions": {"KHR_lights_punctual": {"light": 1}}},
            {"name": "camera", "camera": 0, "translation": [0, 1.2, 6.5],
             "rotation": [-0.1305262, 0, 0, 0.9914449]},
        ],
        "cameras": [{"type": "perspective",
                     "perspective": {"yfov": 0.7, "aspectRatio": 1.5, "znear": 0.1}}],
        "meshes": [
            {"name": "ground", "primitives": [
                {"attributes": {"POSITION": ground_pos}, "indices": ground_idx, "material": 0}]},
            {"name": "ball", "primitives": [
                {"attributes": {"POSITION": ball_pos, "NORMAL": ball_nrm}, "indices": ball_idx,
                 "material": 1}]},
            {"name": "glass ball", "primitives": [
                {"attributes": {"POSITION": ball_pos, "NORMAL": ball_nrm}, "indices": ball_idx,
                 "material": 2}]},
            {"name": "ribbon and disc", "primitives": [
                {"attributes": {"POSITION": ribbon_pos}, "mode": 5, "material": 3},
                {"attributes": {"POSITION": disc_pos}, "mode": 6}]},
        ],
        "materials": [
            {"name": "floor", "pbrMetallicRoughness": {
                "baseColorFactor": [0.7, 0.65, 0.6, 1], "metallicFactor": 0,
                "roughnessFactor": 0.9}},
            {"name": "gold", "pbrMetallicRoughness": {
                "baseColorFactor": [1, 0.78, 0.34, 1], "metallicFactor": 1,
                "roughnessFactor": 0.2}},
            {"name": "glass", "pbrMetallicRoughness": {
                "baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0, "roughnessFactor": 0},
             "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1},
                            "KHR_materials_ior": {"ior": 1.5}}},
            {"name": "glow", "pbrMetallicRoughness": {
                "baseColorFactor": [0.2, 0.2, 0.2, 1], "metallicFactor": 0,
                "roughnessFactor": 1},
             "emissiveFactor": [0.2, 0.6, 1],
             "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 1.5}}},
        ],
        "accessors": buf.accessors,
        "bufferViews": buf.views,
        "buffers": [{"byteLength": len(buf.data), "uri": "shelf.bin"}],
    }
    os.makedirs(args.out_dir, exist_ok=True)
    with open(os.path.join(args.out_dir, "shelf.bin"), "wb") as f:
        f.write(bytes(buf.data))
    with open(os.path.join(args.out_dir, "shelf.gltf"), "w") as f:
        json.dump(gltf, f, indent=1)
        f.write("\n")


if __name__ == "__main__":
    main()
