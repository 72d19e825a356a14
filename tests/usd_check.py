"""Real-reader check: Pixar's usd-core opens the USD stage of a weft bake, and the points at every
time code equal the PC2 cache of the same bake (float32, to the last bit or one ulp).

    python tests/usd_check.py BAKE/tablecloth.usda BAKE/tablecloth.pc2
"""
import math
import struct
import sys

from pxr import Usd, UsdGeom

usda, pc2 = sys.argv[1], sys.argv[2]
stage = Usd.Stage.Open(usda)
assert stage, f"usd-core could not open {usda}"
assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y, UsdGeom.GetStageUpAxis(stage)
assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
fps = stage.GetTimeCodesPerSecond()
mesh = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("cloth"))
assert mesh, "no Mesh `cloth` under the default prim"
points = mesh.GetPointsAttr()

with open(pc2, "rb") as f:
    data = f.read()
magic, version, vertices, start, rate, samples = struct.unpack("<12siiffi", data[:32])
assert magic == b"POINTCACHE2\0"
cache = struct.unpack(f"<{vertices * samples * 3}f", data[32:])

codes = points.GetTimeSamples()
assert len(codes) == samples, (len(codes), samples)
counts = mesh.GetFaceVertexCountsAttr().Get()
indices = mesh.GetFaceVertexIndicesAttr().Get()
assert sum(counts) == len(indices) and max(indices) < vertices
worst_ulps = 0
for s, code in enumerate(codes):
    assert code == start + s * rate, (code, s)
    pts = points.Get(code)
    assert len(pts) == vertices
    for v in range(vertices):
        for k in range(3):
            ours = cache[(s * vertices + v) * 3 + k]
            theirs = pts[v][k]
            ulp = math.ulp(struct.unpack("<f", struct.pack("<f", ours))[0]) * 2 ** 29 if ours else 1e-45
            worst_ulps = max(worst_ulps, abs(theirs - ours) / ulp)
assert worst_ulps <= 1.0, f"points differ by {worst_ulps} ulp"
normals = mesh.GetNormalsAttr()
shading = "no normals"
if normals.HasAuthoredValue() or normals.GetTimeSamples():
    assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex, mesh.GetNormalsInterpolation()
    assert len(normals.GetTimeSamples()) == samples, len(normals.GetTimeSamples())
    for code in normals.GetTimeSamples():
        n = normals.Get(code)
        assert len(n) == vertices
        assert all(abs(math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) - 1) < 1e-5 for v in n)
    shading = "unit vertex normals at every time code"
st = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
uv = "no texture coordinates"
if st:
    assert st.GetInterpolation() == UsdGeom.Tokens.faceVarying, st.GetInterpolation()
    assert len(st.GetIndices()) == sum(counts), (len(st.GetIndices()), sum(counts))
    uv = f"{len(st.Get())} face-varying texture coordinates"
print(
    f"usd-core {'.'.join(map(str, Usd.GetVersion()))} read {usda}: {samples} time samples of "
    f"{vertices} points at {fps:g} fps equal the PC2 cache (worst {worst_ulps:g} ulp), {uv}, {shading}"
)
