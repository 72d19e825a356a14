"""Real-reader check: Pixar's usd-core opens the rigid bodies' stage of a weft bake, and every
body's world transform at every time code puts it where weft's bodies.json says (to float32).

    python tests/usd_bodies_check.py BAKE/bodies.usda BAKE/bodies.json
"""
import json
import sys

from pxr import Gf, Usd, UsdGeom


def require(ok, message):
    # Not `assert`: it vanishes under python -O, and the check would pass whatever it read.
    if not ok:
        raise SystemExit(f"FAIL: {message}")


usda, track = sys.argv[1], sys.argv[2]
stage = Usd.Stage.Open(usda)
require(stage, f"usd-core could not open {usda}")
doc = json.load(open(track))
root = stage.GetDefaultPrim()
cache = UsdGeom.XformCache()
worst = 0.0
for k, name in enumerate(doc["bodies"]):
    prim = root.GetChild(name)
    require(prim, f"no prim for body {name}")
    shape = prim.GetChild("shape")
    require(shape and shape.GetTypeName() in ("Cube", "Sphere", "Cylinder", "Capsule"), shape)
    for frame in doc["frames"]:
        cache.SetTime(Usd.TimeCode(frame["frame"]))
        m = cache.GetLocalToWorldTransform(prim)
        t = m.ExtractTranslation()
        want = frame["bodies"][k]["translation"]
        worst = max(worst, max(abs(t[i] - want[i]) for i in range(3)))
        q = m.ExtractRotationQuat()
        x, y, z, w = frame["bodies"][k]["rotation_xyzw"]
        d = abs(Gf.Dot(q, Gf.Quatd(w, x, y, z)))
        require(d > 1 - 1e-5, (name, frame["frame"], q, (x, y, z, w)))
require(worst < 1e-5, f"translations differ by {worst}")
print(
    f"usd-core {'.'.join(map(str, Usd.GetVersion()))} read {usda}: {len(doc['bodies'])} bodies "
    f"at {len(doc['frames'])} time codes where bodies.json puts them (worst {worst:g})"
)
