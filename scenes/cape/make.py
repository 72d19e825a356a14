"""Makes the cape scene's animated body in Blender (through PyPI's `bpy`) and its cape mesh.

    python scenes/cape/make.py [OUT]      # writes OUT/body.obj, body.abc, body.glb, cape.obj

The body is a plain mannequin (legs, hips, a torso, shoulders, a head; one closed mesh of
primitives), skinned to two bones: the hips walk it 1 m forward over 3 s with a small bob, and
the chest twists ±50° against them, so the torso and shoulders deform (the collider is not a
rigid shape). Blender's own exporters write the rest mesh (OBJ, Y-up), the deforming mesh at
every frame of 25 fps from frame 0 at 0 s (Alembic, Blender's Y-up conversion on its Xform), and
the mesh with its skin and the bones' animation (a skinned glTF, GLB). The cape is a 0.56 ×
0.85 m sheet over the shoulders and down the back, its top row of faces the group `collar`.

The files in this folder were made with it (Blender 5.0.1) and are CC0, as the script is.
"""
import math
import os
import sys

import bpy
import bmesh
from mathutils import Matrix, Vector

out = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(__file__))
os.makedirs(out, exist_ok=True)
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = 25
scene.frame_start, scene.frame_end = 0, 75

# The mannequin in Blender's Z-up frame, facing −Y (towards the front view).
bm = bmesh.new()


def add(shape, matrix, **size):
    geom = getattr(bmesh.ops, f"create_{shape}")(bm, matrix=matrix, calc_uvs=False, **size)
    return geom["verts"]


for side in (-1, 1):  # legs
    add("cone", Matrix.Translation((0.1 * side, 0, 0.45)), segments=12, radius1=0.075,
        radius2=0.075, depth=0.9, cap_ends=True)
add("cone", Matrix.Translation((0, 0, 0.98)), segments=16, radius1=0.17, radius2=0.17,
    depth=0.2, cap_ends=True)  # hips
add("cone", Matrix.Translation((0, 0, 1.25)), segments=16, radius1=0.15, radius2=0.18,
    depth=0.4, cap_ends=True)  # torso
add("cone", Matrix.Translation((0, 0, 1.47)) @ Matrix.Rotation(math.pi / 2, 4, "Y"),
    segments=12, radius1=0.075, radius2=0.075, depth=0.5, cap_ends=True)  # shoulders
add("uvsphere", Matrix.Translation((0, 0, 1.72)), u_segments=16, v_segments=8, radius=0.11)  # head
mesh = bpy.data.meshes.new("Body")
bm.to_mesh(mesh)
bm.free()
body = bpy.data.objects.new("Body", mesh)
scene.collection.objects.link(body)

# Two bones: hips (root) and chest; weights blend between 1.05 m and 1.3 m of height.
armature = bpy.data.armatures.new("Rig")
rig = bpy.data.objects.new("Rig", armature)
scene.collection.objects.link(rig)
bpy.context.view_layer.objects.active = rig
bpy.ops.object.mode_set(mode="EDIT")
hips = armature.edit_bones.new("hips")
hips.head, hips.tail = (0, 0, 0.0), (0, 0, 1.05)
chest = armature.edit_bones.new("chest")
chest.head, chest.tail = (0, 0, 1.05), (0, 0, 1.7)
chest.parent = hips
bpy.ops.object.mode_set(mode="OBJECT")
groups = {name: body.vertex_groups.new(name=name) for name in ("hips", "chest")}
for v in mesh.vertices:
    s = min(1.0, max(0.0, (v.co.z - 1.05) / 0.25))
    groups["chest"].add([v.index], s, "REPLACE")
    groups["hips"].add([v.index], 1.0 - s, "REPLACE")
body.modifiers.new("Rig", "ARMATURE").object = rig

pose = rig.pose.bones
pose["chest"].rotation_mode = "XYZ"
for frame in range(0, 76):
    t = frame / 25.0
    # Bone space: a bone along +Z has its Y axis up and its Z axis towards −Y (forward).
    pose["hips"].location = (0.0, 0.015 * math.sin(2 * math.pi * t / 0.6), 1.0 * t / 3.0)
    pose["hips"].keyframe_insert("location", frame=frame)
    # The chest's Y axis is the spine: a twist about it turns the torso.
    pose["chest"].rotation_euler = (0.0, math.radians(50) * math.sin(2 * math.pi * t / 2.0), 0.0)
    pose["chest"].keyframe_insert("rotation_euler", frame=frame)

# The rest mesh and the deforming one, by Blender's exporters (both Y-up: −Y forward becomes +Z).
for o in scene.objects:
    o.select_set(o is body)
bpy.context.view_layer.objects.active = body
scene.frame_set(0)
bpy.ops.wm.obj_export(filepath=f"{out}/body.obj", export_selected_objects=True,
                      apply_modifiers=False, export_uv=False, export_normals=False,
                      export_materials=False, forward_axis="NEGATIVE_Z", up_axis="Y")
bpy.ops.wm.alembic_export(filepath=f"{out}/body.abc", start=0, end=75, selected=True,
                          uvs=False, normals=False, face_sets=False, as_background_job=False)
# The same body as a skinned glTF (the mesh, the two joints and their sampled animation), which
# weft skins itself.
rig.select_set(True)
bpy.ops.export_scene.gltf(filepath=f"{out}/body.glb", export_format="GLB", use_selection=True,
                          export_animations=True, export_skins=True, export_yup=True,
                          export_normals=False, export_texcoords=False, export_materials="NONE",
                          export_frame_range=True)

# The cape, in weft's frame (Y-up, the body facing +Z), its rows 3.5 cm apart along a profile
# in (z, y): over the shoulders 2 cm off them (an arc about their axis), then clear of the
# torso's top edge, then straight down 2 cm behind its back. Its top row of faces is the collar.
rows, cols = 24, 16
spacing = 0.85 / rows
arc = [(-0.095 * math.cos(math.radians(a)), 1.47 + 0.095 * math.sin(math.radians(a)))
       for a in range(80, 29, -5)]
profile = arc + [(-0.2, 1.45), (-0.2, 0.0)]


def along(d):
    # The point at distance d along the profile.
    for (z0, y0), (z1, y1) in zip(profile, profile[1:]):
        n = math.hypot(z1 - z0, y1 - y0)
        if d <= n:
            return z0 + (z1 - z0) * d / n, y0 + (y1 - y0) * d / n
        d -= n
    raise ValueError("past the profile")


with open(f"{out}/cape.obj", "w") as f:
    f.write("# The cape of scenes/cape (made by make.py): 0.56 m wide, 0.85 m long.\n")
    for r in range(rows + 1):
        z, y = along(r * spacing)
        for c in range(cols + 1):
            f.write(f"v {-0.28 + 0.56 * c / cols:.6f} {y:.6f} {z:.6f}\n")
    for r in range(rows):
        f.write("g collar\n" if r == 0 else ("g cape\n" if r == 1 else ""))
        for c in range(cols):
            a = r * (cols + 1) + c + 1
            f.write(f"f {a} {a + cols + 1} {a + cols + 2} {a + 1}\n")
print(f"wrote {out}/body.obj, body.abc, body.glb and cape.obj")
