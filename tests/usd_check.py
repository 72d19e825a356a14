"""Real-reader check: Pixar's usd-core opens the USD stage of a weft bake, and the points at every
time code equal the PC2 cache of the same bake (float32, to the last bit or one ulp).

    python tests/usd_check.py BAKE/tablecloth.usda BAKE/tablecloth.pc2
"""
import math
import struct
import sys

from pxr import Usd, UsdGeom


def require(ok, message):
    # Not `assert`: it vanishes under python -O, and the check would pass whatever it read.
    if not ok:
        raise SystemExit(f"FAIL: {message}")


usda, pc2 = sys.argv[1], sys.argv[2]
stage = Usd.Stage.Open(usda)
require(stage, f"usd-core could not open {usda}")
require(UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y, UsdGeom.GetStageUpAxis(stage))
require(UsdGeom.GetStageMetersPerUnit(stage) == 1.0, 'UsdGeom.GetStageMetersPerUnit(stage) == 1.0')
fps = stage.GetTimeCodesPerSecond()
mesh = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("cloth"))
require(mesh, "no Mesh `cloth` under the default prim")
points = mesh.GetPointsAttr()

with open(pc2, "rb") as f:
    data = f.read()
magic, version, vertices, start, rate, samples = struct.unpack("<12siiffi", data[:32])
require(magic == b"POINTCACHE2\0", 'magic == b"POINTCACHE2\\0"')
cache = struct.unpack(f"<{vertices * samples * 3}f", data[32:])

codes = points.GetTimeSamples()
require(len(codes) == samples, (len(codes), samples))
# The stage's time range is the samples it holds (a bake that stopped early must not claim more).
require((stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (codes[0], codes[-1]),
        (stage.GetStartTimeCode(), stage.GetEndTimeCode(), codes[0], codes[-1]))
counts = mesh.GetFaceVertexCountsAttr().Get()
indices = mesh.GetFaceVertexIndicesAttr().Get()
require(sum(counts) == len(indices) and max(indices) < vertices, 'sum(counts) == len(indices) and max(indices) < vertices')
worst_ulps = 0
for s, code in enumerate(codes):
    require(code == start + s * rate, (code, s))
    pts = points.Get(code)
    require(len(pts) == vertices, 'len(pts) == vertices')
    for v in range(vertices):
        for k in range(3):
            ours = cache[(s * vertices + v) * 3 + k]
            theirs = pts[v][k]
            ulp = math.ulp(struct.unpack("<f", struct.pack("<f", ours))[0]) * 2 ** 29 if ours else 1e-45
            worst_ulps = max(worst_ulps, abs(theirs - ours) / ulp)
require(worst_ulps <= 1.0, f"points differ by {worst_ulps} ulp")
normals = mesh.GetNormalsAttr()
shading = "no normals"
if normals.HasAuthoredValue() or normals.GetTimeSamples():
    require(mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex, mesh.GetNormalsInterpolation())
    require(len(normals.GetTimeSamples()) == samples, len(normals.GetTimeSamples()))
    for code in normals.GetTimeSamples():
        n = normals.Get(code)
        require(len(n) == vertices, 'len(n) == vertices')
        require(all(abs(math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) - 1) < 1e-5 for v in n), 'all(abs(math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) - 1) < 1e-5 for v in n)')
    shading = "unit vertex normals at every time code"
st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
uv = "no texture coordinates"
if st:
    require(st.GetInterpolation() == UsdGeom.Tokens.faceVarying, st.GetInterpolation())
    require(len(st.GetIndices()) == sum(counts), (len(st.GetIndices()), sum(counts)))
    uv = f"{len(st.Get())} face-varying texture coordinates"
print(
    f"usd-core {'.'.join(map(str, Usd.GetVersion()))} read {usda}: {samples} time samples of "
    f"{vertices} points at {fps:g} fps equal the PC2 cache (worst {worst_ulps:g} ulp), {uv}, {shading}"
)
