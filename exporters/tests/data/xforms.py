"""Wrote xforms.abc with the Alembic library itself (PyPI's alembic3d 1.8.12): a triangle under
two nested Xforms (translate, rotate about Z, scale; then rotate about (1, 1, 0), translate),
and prints the triangle's world-space points as the library composes them, which
`exporters/src/abc.rs` checks its reader against.

    python exporters/tests/data/xforms.py     # in exporters/tests/data/
"""
import alembic3d as alembic, imath
from alembic3d.Abc import OArchive
from alembic3d.AbcGeom import OPolyMesh, OPolyMeshSchemaSample, OXform, XformSample, XformOp, XformOperationType
from alembic3d.AbcCoreAbstract import TimeSampling as TS
arch = OArchive("xf.abc")
tsi = arch.addTimeSampling(TS(1.0/25.0, 0.0))
x = OXform(arch.getTop(), "outer", tsi)
s = XformSample(); s.setTranslation(imath.V3d(1, 2, 3)); s.setZRotation(90); s.setScale(imath.V3d(2,2,2)); x.getSchema().set(s)
y = OXform(x, "inner", tsi)
s2 = XformSample(); s2.setRotation(imath.V3d(1,1,0), 30); s2.setTranslation(imath.V3d(0.5,0,0)); y.getSchema().set(s2)
mesh = OPolyMesh(y, "m", tsi)
P = imath.V3fArray(3)
for i,(a,b,c) in enumerate([(1,0,0),(0,1,0),(0.3,0.2,1)]): P[i]=imath.V3f(a,b,c)
idx = imath.IntArray(3)
for i in range(3): idx[i]=i
cnt = imath.IntArray(1); cnt[0]=3
mesh.getSchema().set(OPolyMeshSchemaSample(P, idx, cnt))
del mesh, y, x, arch
from alembic3d.Abc import IArchive, WrapExistingFlag
from alembic3d.AbcGeom import IXform
a = IArchive("xf.abc"); o = a.getTop().getChild(0); i = o.getChild(0)
M = IXform(i, WrapExistingFlag.kWrapExisting).getSchema().getValue().getMatrix() * IXform(o, WrapExistingFlag.kWrapExisting).getSchema().getValue().getMatrix()
for (a_,b,c) in [(1,0,0),(0,1,0),(0.3,0.2,1)]:
    print(imath.V3d(a_,b,c)*M)
