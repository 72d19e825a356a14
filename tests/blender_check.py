"""Real-reader check (.ci/run): Blender's own importers, through the `bpy`
module, read a weft bake. The rest OBJ is imported and driven by the PC2 and the MDD cache through
Blender's Mesh Cache modifier, the GLB is imported with its shape-key animation, the USD stage
and the Alembic archive through the Mesh Sequence Cache modifier, and at every frame the mesh
Blender evaluates must equal the PC2 cache (float32 to 1e-5 of the extent; Alembic to the bit).

    python tests/blender_check.py BAKE NAME      # BAKE/NAME_rest.obj, NAME.pc2, NAME.mdd, NAME.glb
                                                 # (and NAME.usda, NAME.abc where they exist)
"""
import struct
import sys

import bpy


def require(ok, message):
    # Not `assert`: it vanishes under python -O, and the check would pass whatever it read.
    if not ok:
        raise SystemExit(f"FAIL: {message}")


bake, name = sys.argv[1], sys.argv[2]
with open(f"{bake}/{name}.pc2", "rb") as f:
    data = f.read()
magic, version, vertices, start, rate, samples = struct.unpack("<12siiffi", data[:32])
require(magic == b"POINTCACHE2\0", f"{bake}/{name}.pc2 is not a PC2 cache")
cache = struct.unpack(f"<{vertices * samples * 3}f", data[32:])
extent = max(abs(c) for c in cache) or 1.0


def frame(s):
    return [cache[(s * vertices + v) * 3:(s * vertices + v) * 3 + 3] for v in range(vertices)]


def evaluated(obj, convert=lambda p: p):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = obj.evaluated_get(depsgraph).to_mesh()
    world = obj.matrix_world
    points = [convert(tuple(world @ v.co)) for v in mesh.vertices]
    obj.evaluated_get(depsgraph).to_mesh_clear()
    return points


def compare(label, obj, convert=lambda p: p, exact=False):
    worst = 0.0
    for s in range(samples):
        bpy.context.scene.frame_set(s)
        got = evaluated(obj, convert)
        require(len(got) == vertices, f"{label}: {len(got)} vertices, the cache has {vertices}")
        want = frame(s)
        worst = max(worst, max(abs(g[k] - w[k]) for g, w in zip(got, want) for k in range(3)))
    require(worst == 0.0 if exact else worst <= 1e-5 * extent, f"{label}: Blender's mesh is {worst} from the cache")
    print(f"  {label}: {samples} frames equal the PC2 cache (worst {worst:.2e})")


bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.frame_start, scene.frame_end = 0, samples - 1
# The cache's frames are at 1/fps s (the PC2 header counts frames; the bake's fps is 25 unless
# given as the third argument); the glTF importer places keys at time × fps.
scene.render.fps = int(sys.argv[3]) if len(sys.argv) > 3 else 25
# No axis conversion: Blender's coordinates are the file's.
bpy.ops.wm.obj_import(filepath=f"{bake}/{name}_rest.obj", forward_axis="Y", up_axis="Z")
rest = bpy.context.selected_objects[0]
for fmt in ("PC2", "MDD"):
    mod = rest.modifiers.new(fmt, "MESH_CACHE")
    mod.cache_format = fmt
    mod.filepath = f"{bake}/{name}.{fmt.lower()}"
    mod.forward_axis, mod.up_axis = "POS_Y", "POS_Z"
    mod.frame_start = 0.0
    compare(f"Mesh Cache modifier, {fmt}", rest)
    rest.modifiers.remove(mod)

# glTF: Blender turns Y-up into Z-up, (x, y, z) → (x, −z, y); turn it back.
bpy.ops.import_scene.gltf(filepath=f"{bake}/{name}.glb")
glb = next(o for o in bpy.context.scene.objects if o.type == "MESH" and o is not rest and o.data.shape_keys)
compare("glTF importer, shape keys", glb, lambda p: (p[0], p[2], -p[1]))
# USD: the stage's Mesh, its points read by the Mesh Sequence Cache modifier; Blender turns a Y-up
# stage into Z-up.
import os

if os.path.exists(f"{bake}/{name}.usda"):
    before = set(bpy.context.scene.objects)
    bpy.ops.wm.usd_import(filepath=f"{bake}/{name}.usda")
    usd = next(o for o in bpy.context.scene.objects if o not in before and o.type == "MESH")
    compare("USD importer, time-sampled points", usd, lambda p: (p[0], p[2], -p[1]))
# Alembic: the archive's PolyMesh, its P read by the Mesh Sequence Cache modifier at every frame;
# Blender turns Alembic's Y-up into Z-up, (x, y, z) → (x, −z, y), which is exact, so the points
# must equal the PC2's to the bit.
if os.path.exists(f"{bake}/{name}.abc"):
    before = set(bpy.context.scene.objects)
    result = bpy.ops.wm.alembic_import(filepath=f"{bake}/{name}.abc", as_background_job=False)
    require(result == {"FINISHED"}, f"Blender's Alembic importer: {result}")
    abc = next(o for o in bpy.context.scene.objects if o not in before and o.type == "MESH")
    require(any(m.type == "MESH_SEQUENCE_CACHE" for m in abc.modifiers), "a Mesh Sequence Cache modifier")
    compare("Alembic importer, Mesh Sequence Cache", abc, lambda p: (p[0], p[2], -p[1]), exact=True)
print(f"Blender {bpy.app.version_string} read {bake}/{name}.*")
