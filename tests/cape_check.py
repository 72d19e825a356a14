"""Real-reader check (.ci/run): a cape baked on a body that Blender animated and wrote as
Alembic (scenes/cape/make.py, run in CI by the same `bpy`), checked in Blender against the body
itself, independently of weft's contact code:

- Blender's Alembic importer plays the body; at every frame its evaluated mesh, split into its
  closed pieces (legs, hips, torso, shoulders, head: they overlap, so each is a solid of its own),
  is a BVH tree, and no cape vertex lies inside any piece (rays from it cross the piece's
  surface an odd number of times: two of three) deeper than 1 mm;
- the collar (the cape's vertex group `collar`) stays on the shoulders: within 5 mm of its
  distance from the body at rest, at every frame;
- the cape goes where the body goes: its centre moves forward as far as the hips do, within 10 cm.

    python tests/cape_check.py BAKE BODY.abc CAPE.obj     # BAKE/cape.pc2 from weft bake
"""
import struct
import sys

import bpy
from mathutils import Vector
from mathutils.bvhtree import BVHTree


def require(ok, message):
    # Not `assert`: it vanishes under python -O, and the check would pass whatever it read.
    if not ok:
        raise SystemExit(f"FAIL: {message}")


bake, body_abc, cape_obj = sys.argv[1], sys.argv[2], sys.argv[3]
with open(f"{bake}/cape.pc2", "rb") as f:
    data = f.read()
magic, _, vertices, start, rate, samples = struct.unpack("<12siiffi", data[:32])
require(magic == b"POINTCACHE2\0", "cape.pc2 is a PC2 cache")
cache = struct.unpack(f"<{vertices * samples * 3}f", data[32:])
collar, group = set(), None
count = 0
with open(cape_obj) as f:
    for line in f:
        if line.startswith("v "):
            count += 1
        elif line.startswith("g "):
            group = line.split()[1]
        elif line.startswith("f ") and group == "collar":
            collar.update(int(c.split("/")[0]) - 1 for c in line.split()[1:])
require(count == vertices, f"the cache has {vertices} vertices, the cape {count}")
require(collar, "the cape has a collar")


def cape(s):
    # weft's Y-up metres as Blender's Z-up world: (x, y, z) → (x, −z, y).
    return [Vector((cache[o], -cache[o + 2], cache[o + 1]))
            for o in range((s * vertices) * 3, (s + 1) * vertices * 3, 3)]


bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = 25
result = bpy.ops.wm.alembic_import(filepath=body_abc, as_background_job=False)
require(result == {"FINISHED"}, f"Blender imports the body: {result}")
body = next(o for o in scene.objects if o.type == "MESH")

# The pieces, from the rest topology (the Mesh Sequence Cache keeps it).
mesh = body.data
parent = list(range(len(mesh.vertices)))


def find(i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


for e in mesh.edges:
    a, b = find(e.vertices[0]), find(e.vertices[1])
    parent[a] = b
pieces = {}
for p in mesh.polygons:
    pieces.setdefault(find(p.vertices[0]), []).append(list(p.vertices))
pieces = list(pieces.values())


def trees(frame):
    scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = body.evaluated_get(depsgraph).to_mesh()
    world = body.matrix_world
    points = [world @ v.co for v in evaluated.vertices]
    body.evaluated_get(depsgraph).to_mesh_clear()
    return [BVHTree.FromPolygons(points, polys) for polys in pieces], points


RAYS = [Vector(d).normalized() for d in ((0.37, 0.29, 0.88), (-0.61, 0.52, -0.33), (0.13, -0.94, 0.21))]


def odd(tree, p, ray):
    # How many times the ray from p crosses the surface, mod 2 (each hit stepped past by 10 µm).
    crossings, origin = 0, p
    while crossings < 100:
        location, _, _, _ = tree.ray_cast(origin, ray)
        if location is None:
            break
        crossings += 1
        origin = location + ray * 1e-5
    return crossings % 2 == 1


def inside(tree, p):
    # A closed piece holds p when rays from it cross its surface an odd number of times: the
    # vote of three rays, so one that grazes an edge (counted twice or not at all) is outvoted.
    return sum(odd(tree, p, ray) for ray in RAYS) >= 2


def depth_and_distance(trees_, p):
    # How deep inside the body (positive inside, 0 outside) and how far from its surface.
    deepest, nearest = 0.0, 1e9
    for t in trees_:
        _, _, _, distance = t.find_nearest(p)
        if distance is None:
            continue
        nearest = min(nearest, distance)
        if inside(t, p):
            deepest = max(deepest, distance)
    return deepest, nearest


rest_trees, rest_points = trees(0)
rest = cape(0)
collar_rest = {i: depth_and_distance(rest_trees, rest[i])[1] for i in collar}
hips0 = sum((p for p in rest_points), Vector()) / len(rest_points)
worst_inside, worst_collar = 0.0, 0.0
for s in range(samples):
    frame = round(start + s * rate)
    t, points = trees(frame)
    x = cape(s)
    for i, p in enumerate(x):
        deep, near = depth_and_distance(t, p)
        worst_inside = max(worst_inside, deep)
        require(deep <= 1e-3, f"frame {frame}: cape vertex {i} is {deep * 1000:.1f} mm inside the body")
        if i in collar:
            off = abs(near - collar_rest[i])
            worst_collar = max(worst_collar, off)
            require(off <= 5e-3, f"frame {frame}: collar vertex {i} left the shoulders by {off * 1000:.1f} mm")
moved_body = (sum(points, Vector()) / len(points) - hips0)
moved_cape = sum(x, Vector()) / len(x) - sum(rest, Vector()) / len(rest)
require(moved_body.length > 0.5, f"the body walked ({moved_body.length:.2f} m)")
require((moved_cape - moved_body).length < 0.1,
        f"the cape's centre moved {moved_cape}, the body's {moved_body}")
print(f"Blender {bpy.app.version_string}: {samples} frames of the cape against the body it played from "
      f"{body_abc}: deepest {worst_inside * 1000:.2f} mm inside (1 mm allowed), the collar within "
      f"{worst_collar * 1000:.2f} mm of the shoulders, both {moved_body.length:.2f} m forward")
