"""Real-reader check (.ci/run): the Alembic project's own library, through its Python bindings
(PyPI's alembic3d, Alembic 1.8.12 built as PyAlembic), reads an archive weft baked and finds:

- one PolyMesh per cloth, named after it, its time sampling uniform at the bake's fps from the
  PC2's first frame, and as many samples as the PC2 has frames;
- at every sample `P` equal to the PC2 frame, float for float (0 ulp), and `.selfBnds` the exact
  bounds of those points;
- the faces of the rest OBJ, each wound the other way (Alembic's clockwise order), and, where the
  OBJ has texture coordinates, a face-varying indexed `uv` equal to them corner by corner;
- where the input had normals, `N` at every sample: each vertex's unit normal, along the
  area-weighted normals of its faces;
- with bodies.json beside it, an Xform per rigid body whose matrix at every sample carries the
  body's translation and rotation.

    python tests/alembic_check.py BAKE NAME [FPS]
    # BAKE/NAME.abc, NAME.pc2, NAME_rest.obj (or the textured NAME_obj/NAME_0000.obj)
"""
import json
import math
import os
import struct
import sys

import alembic3d as alembic
from alembic3d.Abc import IArchive, WrapExistingFlag
from alembic3d.AbcGeom import GeometryScope, IPolyMesh, IXform


def require(ok, message):
    # Not `assert`: it vanishes under python -O, and the check would pass whatever it read.
    if not ok:
        raise SystemExit(f"FAIL: {message}")


bake, name = sys.argv[1], sys.argv[2]
fps = float(sys.argv[3]) if len(sys.argv) > 3 else 25.0
with open(f"{bake}/{name}.pc2", "rb") as f:
    data = f.read()
magic, _, vertices, start, rate, samples = struct.unpack("<12siiffi", data[:32])
require(magic == b"POINTCACHE2\0", f"{bake}/{name}.pc2 is not a PC2 cache")
cache = struct.unpack(f"<{vertices * samples * 3}f", data[32:])

faces, texcoords, corner_uv = [], [], []
# The textured OBJ frames carry the input's texture coordinates where the bake wrote them.
textured = f"{bake}/{name}_obj/{name}_0000.obj"
with open(textured if os.path.exists(textured) else f"{bake}/{name}_rest.obj") as f:
    for line in f:
        if line.startswith("vt "):
            texcoords.append(tuple(float(x) for x in line.split()[1:3]))
        elif line.startswith("f "):
            corners = [c.split("/") for c in line.split()[1:]]
            faces.append([int(c[0]) - 1 for c in corners])
            corner_uv.append([int(c[1]) - 1 if len(c) > 1 and c[1] else None for c in corners])

archive = IArchive(f"{bake}/{name}.abc")
info = alembic.Abc.GetArchiveInfo(archive)
require(info["appName"].startswith("weft "), f"the archive names its application: {info}")
top = archive.getTop()
meshes = [top.getChild(i) for i in range(top.getNumChildren())
          if IPolyMesh.matches(top.getChild(i).getMetaData())]
require([m.getName() for m in meshes] == [name], f"one PolyMesh named {name}: {[m.getName() for m in meshes]}")
schema = IPolyMesh(meshes[0], WrapExistingFlag.kWrapExisting).getSchema()
require(schema.getNumSamples() == samples, f"{schema.getNumSamples()} samples, the PC2 has {samples}")
ts = schema.getTimeSampling()
for s in range(samples):
    want = (start + s * rate) / fps
    require(abs(ts.getSampleTime(s) - want) < 1e-9, f"sample {s} at {ts.getSampleTime(s)} s, not {want}")

positions = schema.getPositionsProperty()
bounds = schema.getSelfBoundsProperty()
for s in range(samples):
    points = positions.getValue(s)
    require(len(points) == vertices, f"sample {s}: {len(points)} points, the PC2 has {vertices}")
    for v in range(vertices):
        p, o = points[v], (s * vertices + v) * 3
        if (p.x, p.y, p.z) != cache[o:o + 3]:
            raise SystemExit(f"FAIL: sample {s} vertex {v}: {p} in the archive, {cache[o:o + 3]} in the PC2")
    box = bounds.getValue(s)
    for k, axis in enumerate("xyz"):
        column = cache[s * vertices * 3 + k:(s + 1) * vertices * 3:3]
        lo, hi = getattr(box.min(), axis), getattr(box.max(), axis)
        require((lo, hi) == (min(column), max(column)), f"sample {s}: .selfBnds {axis} {lo}..{hi}")

# Normals, where the input had them: unit vectors along the area-weighted normals of the
# faces around each vertex (counter-clockwise in weft's order, outward), at every sample.
normals = schema.getNormalsParam()
if normals.valid():
    require(normals.getScope() == GeometryScope.kVertexScope, "vertex normals")
    for s in range(samples):
        n = normals.getExpandedValue(s).getVals()
        require(len(n) == vertices, f"sample {s}: {len(n)} normals for {vertices} vertices")
        p = cache[s * vertices * 3:(s + 1) * vertices * 3]
        acc = [[0.0, 0.0, 0.0] for _ in range(vertices)]
        for f in faces:
            for k in range(1, len(f) - 1):
                a, b, c = (p[3 * f[0]:3 * f[0] + 3], p[3 * f[k]:3 * f[k] + 3], p[3 * f[k + 1]:3 * f[k + 1] + 3])
                u = [b[i] - a[i] for i in range(3)]
                w = [c[i] - a[i] for i in range(3)]
                cross = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
                for v in (f[0], f[k], f[k + 1]):
                    acc[v] = [acc[v][i] + cross[i] for i in range(3)]
        for v in range(vertices):
            length = math.sqrt(n[v].x ** 2 + n[v].y ** 2 + n[v].z ** 2)
            norm = math.sqrt(sum(x * x for x in acc[v])) or 1.0
            along = (n[v].x * acc[v][0] + n[v].y * acc[v][1] + n[v].z * acc[v][2]) / norm
            require(abs(length - 1.0) < 1e-5 and along > 0.999,
                    f"sample {s} vertex {v}: N {n[v]} is not the unit normal of its faces ({along})")
    print(f"  N: {samples} samples of unit vertex normals along their faces'")

counts = list(schema.getFaceCountsProperty().getValue(0))
indices = list(schema.getFaceIndicesProperty().getValue(0))
require(counts == [len(f) for f in faces], "the face counts are the rest OBJ's")
flat = [i for f in faces for i in reversed(f)]
require(indices == flat, "the face indices are the rest OBJ's, each face wound clockwise")
uv = schema.getUVsParam()
if texcoords and all(c is not None for f in corner_uv for c in f):
    require(uv.valid() and uv.isIndexed() and uv.getScope() == GeometryScope.kFacevaryingScope,
            "an indexed face-varying uv")
    value = uv.getIndexedValue(0)
    vals, idx = value.getVals(), value.getIndices()
    corners = [c for f in corner_uv for c in reversed(f)]
    require(len(idx) == len(corners), f"{len(idx)} uv indices for {len(corners)} corners")
    for k, c in enumerate(corners):
        got, want = vals[idx[k]], texcoords[c]
        require(abs(got.x - want[0]) < 1e-6 and abs(got.y - want[1]) < 1e-6,
                f"corner {k}: uv {got}, the OBJ has {want}")
    print(f"  uv: {len(corners)} corners equal the OBJ's texture coordinates")

bodies_json = f"{bake}/bodies.json"
if os.path.exists(bodies_json):
    with open(bodies_json) as f:
        bodies = json.load(f)
    for b, body in enumerate(bodies["bodies"]):
        xform = IXform(top.getChild(body), WrapExistingFlag.kWrapExisting).getSchema()
        require(xform.getNumSamples() == len(bodies["frames"]), f"{body}: {xform.getNumSamples()} samples")
        for s, frame in enumerate(bodies["frames"]):
            m = xform.getValue(alembic.Abc.ISampleSelector(ts.getSampleTime(s))).getMatrix()
            t, (x, y, z, w) = frame["bodies"][b]["translation"], frame["bodies"][b]["rotation_xyzw"]
            # Row vectors: the rows are the rotated axes, the last row the translation.
            r = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
            worst = max(max(abs(m[3][k] - t[k]) for k in range(3)),
                        max(abs(m[i][j] - r[j][i]) for i in range(3) for j in range(3)))
            scale = max(1.0, max(abs(c) for c in t))
            require(worst < 1e-5 * scale, f"{body} sample {s}: the matrix is {worst} from bodies.json")
        print(f"  Xform {body}: {len(bodies['frames'])} samples carry bodies.json's poses")
print(f"alembic3d (Alembic {info['libraryVersionString']!r} reader {alembic.Abc.GetLibraryVersion() if hasattr(alembic.Abc, 'GetLibraryVersion') else ''}) "
      f"read {bake}/{name}.abc: {samples} samples of {vertices} points equal the PC2, 0 ulp")
