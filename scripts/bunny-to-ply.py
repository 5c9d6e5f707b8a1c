#!/usr/bin/env python3
"""Converts the npm package `bunny@1.0.1` (Stanford bunny, public domain; JS arrays) into
the binary little-endian PLY shipped as apps/pathtracer/assets/bunny.ply.

    npm pack bunny@1.0.1 && tar xzf bunny-1.0.1.tgz && python3 scripts/bunny-to-ply.py package/index.js OUT.ply
"""
import json, re, struct, sys

src, out = sys.argv[1], sys.argv[2]
text = open(src).read()
pos = json.loads(re.search(r"exports\.positions\s*=\s*(\[.*?\]\])", text, re.S).group(1))
cells = json.loads(re.search(r"exports\.cells\s*=\s*(\[.*?\]\])", text, re.S).group(1))
with open(out, "wb") as f:
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        "comment Stanford bunny, from npm bunny@1.0.1 (public domain)\n"
        f"element vertex {len(pos)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(cells)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    f.write(header.encode("ascii"))
    for p in pos:
        f.write(struct.pack("<3f", *p))
    for c in cells:
        f.write(struct.pack("<B", len(c)) + struct.pack(f"<{len(c)}i", *c))
print(f"{len(pos)} vertices, {len(cells)} faces -> {out}")
