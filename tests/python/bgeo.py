"""A reader of Houdini's classic binary geometry (`.bgeo`, version 5, "Bgeo" magic), plain or
gzip-compressed (`.bgeo.gz`), as partio and droplet write it. No package on PyPI reads this
format (partio is not there), so the read-back test uses this one, written from the format's
description rather than from droplet's writer.

Layout, every number big-endian:
  "Bgeo" "V" int32 version
  int32 points, primitives, point groups, primitive groups,
        point attributes, vertex attributes, primitive attributes, detail attributes
  point attribute definitions: uint16 name length, name, uint16 size, int32 type, defaults
  points: float32 x y z w, then each attribute's `size` 32-bit values
  primitive attribute definitions, primitives (only particle systems, type 0x8000)
  detail attribute definitions and one value each
  0x00 0xff
Types: 0 float, 1 int, 4 indexed string (a table of strings instead of defaults), 5 vector.
"""

import gzip
import struct

import numpy as np

FLOAT, INT, INDEXED_STRING, VECTOR = 0, 1, 4, 5


class Reader:
    """Big-endian values from a byte string, with a check that nothing is read past its end."""

    def __init__(self, data):
        self.data = data
        self.at = 0

    def take(self, n):
        if self.at + n > len(self.data):
            raise ValueError(f"BGEO ends early: {n} bytes wanted at {self.at} of {len(self.data)}")
        chunk = self.data[self.at:self.at + n]
        self.at += n
        return chunk

    def unpack(self, fmt):
        return struct.unpack(">" + fmt, self.take(struct.calcsize(">" + fmt)))

    def string(self):
        (length,) = self.unpack("H")
        return self.take(length).decode("utf-8")


def read_definitions(r, count):
    """Attribute definitions: a list of (name, type, size); indexed-string tables are skipped."""
    definitions = []
    for _ in range(count):
        name = r.string()
        size, kind = r.unpack("Hi")
        if kind in (FLOAT, INT, VECTOR):
            r.take(4 * size)  # defaults
        elif kind == INDEXED_STRING:
            (n,) = r.unpack("i")
            for _ in range(n):
                r.string()
        else:
            raise ValueError(f"attribute {name!r} has unsupported type {kind}")
        definitions.append((name, kind, size))
    return definitions


def read_bgeo(path):
    """The points of a classic BGEO file: a dict with "P" (n x 3 float32), "w" (n), each point
    attribute by name (float32, or int32 for int and indexed-string attributes; n x size when
    size > 1), and "header" (the nine counts after the magic)."""
    raw = open(path, "rb").read()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    r = Reader(raw)
    if r.take(4) != b"Bgeo":
        raise ValueError("not a classic BGEO file (no 'Bgeo' magic)")
    if r.take(1) != b"V":
        raise ValueError("no 'V' after the magic")
    version, points, prims, point_groups, prim_groups, point_attribs, vertex_attribs, \
        prim_attribs, detail_attribs = r.unpack("9i")
    if version != 5:
        raise ValueError(f"version {version}, only 5 is read")
    if point_groups or prim_groups or vertex_attribs:
        raise ValueError("groups and vertex attributes are not read")
    definitions = read_definitions(r, point_attribs)
    words = 4 + sum(size for _, _, size in definitions)
    body = np.frombuffer(r.take(4 * words * points), dtype=">u4").reshape(points, words)
    as_float = body.view(">f4").astype(np.float32)
    as_int = body.view(">i4").astype(np.int32)
    out = {"header": (version, points, prims, point_groups, prim_groups, point_attribs,
                      vertex_attribs, prim_attribs, detail_attribs),
           "P": as_float[:, 0:3], "w": as_float[:, 3]}
    column = 4
    for name, kind, size in definitions:
        values = (as_float if kind in (FLOAT, VECTOR) else as_int)[:, column:column + size]
        out[name] = values[:, 0] if size == 1 else values
        column += size
    prim_definitions = read_definitions(r, prim_attribs)
    prim_words = sum(size for _, _, size in prim_definitions)
    for _ in range(prims):
        (kind,) = r.unpack("i")
        if kind != 0x8000:
            raise ValueError(f"primitive type {kind:#x}: only particle systems are read")
        (n,) = r.unpack("i")
        r.take(n * (4 if points >= 1 << 16 else 2))
        r.take(4 * prim_words)
    detail_definitions = read_definitions(r, detail_attribs)
    r.take(4 * sum(size for _, _, size in detail_definitions))
    if r.take(2) != b"\x00\xff":
        raise ValueError("no end bytes 0x00 0xff")
    if r.at != len(raw):
        raise ValueError(f"{len(raw) - r.at} bytes after the end")
    out["definitions"] = definitions
    return out
