# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender's scene as a weft scene file, and weft's caches back onto Blender's meshes.

weft works in metres with +Y up; Blender in scene units (``unit_settings.scale_length`` metres
each) with +Z up. A Blender point P goes to weft as s·C·P with C (X, Y, Z) = (X, Z, −Y), a proper
rotation; weft writes its caches back with ``up = "z"`` and ``scale = 1/s``, which is the inverse,
so a cache holds Blender world coordinates. The Mesh Cache modifier replaces *object-space*
coordinates, so a cloth whose object has a transform gets its cache turned into object space.

Cloth meshes are written from the object's own mesh data (not the evaluated one), vertex for
vertex in Blender's order: the cache then lands on the same vertices, the modifiers below the
cache act on it as before, and UV seams (which Blender keeps per face corner) split nothing.
Colliders are written as the viewer sees them (modifiers applied). One whose shape changes
(an armature, shape keys, a deforming modifier) is written as its evaluated mesh at every frame
of the range, in world space, as a PC2 vertex cache that deforms it in weft (`animation`).
"""
import math
import os
import re
import struct

import bpy
import numpy as np
from mathutils import Matrix

# Blender world → weft world (before the unit scale).
TO_WEFT = Matrix(((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0)))

# Material overrides the panel offers: (property, weft's key, label, unit).
OVERRIDES = (
    ("density", "density", "Density", "kg/m²"),
    ("stretch", "stretch", "Stretch", "N/m"),
    ("shear", "shear", "Shear", "N/m"),
    ("bending", "bending", "Bending", "N·m"),
    ("bending_hysteresis", "bending_hysteresis", "Bending Hysteresis", "N·m/m"),
    ("damping", "damping", "Damping", "s"),
    ("friction", "friction", "Friction", ""),
    ("thickness", "thickness", "Thickness", "m"),
)


class ExportError(Exception):
    """A scene weft cannot bake, said in the user's terms."""


def unit_scale(scene):
    """Metres per Blender unit."""
    return scene.unit_settings.scale_length or 1.0


def file_name(name, taken):
    """A name for files and weft's scene: letters, digits, `-` and `_`, unique in `taken`."""
    base = re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_") or "object"
    candidate, k = base, 1
    while candidate in taken:
        k += 1
        candidate = f"{base}_{k}"
    taken.add(candidate)
    return candidate


def points_to_weft(points, matrix, s):
    """(n, 3) Blender points under `matrix` (4×4) as weft's metres, Y up."""
    m = np.array(TO_WEFT @ matrix.to_3x3(), dtype=np.float64) * s
    t = np.array(TO_WEFT @ matrix.translation, dtype=np.float64) * s
    return points @ m.T + t


def mesh_points(mesh):
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float64)
    mesh.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def write_obj(path, points, polygons, comment):
    """An OBJ: `v` per point (weft's frame), `f` per polygon (n-gons kept; weft fans them)."""
    lines = [f"# {comment}\n"]
    lines.extend(f"v {p[0]:.9g} {p[1]:.9g} {p[2]:.9g}\n" for p in points)
    lines.extend("f " + " ".join(str(i + 1) for i in poly) + "\n" for poly in polygons)
    with open(path, "w", encoding="utf-8") as f:
        f.writelines(lines)


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ExportError(f"a setting is not a finite number ({v})")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML for {v!r}")


def toml_document(top, tables, arrays):
    """TOML text: `top` keys, then `[name]` tables, then `[[name]]` arrays of tables (each a
    dict whose dict values become sub-tables)."""
    out = [f"{k} = {toml_value(v)}\n" for k, v in top.items()]
    for name, table in tables.items():
        out.append(f"\n[{name}]\n")
        out.extend(f"{k} = {toml_value(v)}\n" for k, v in table.items())
    for name, items in arrays.items():
        for item in items:
            out.append(f"\n[[{name}]]\n")
            subs = {k: v for k, v in item.items() if isinstance(v, dict)}
            out.extend(f"{k} = {toml_value(v)}\n" for k, v in item.items() if k not in subs)
            for k, sub in subs.items():
                out.append(f"[{name}.{k}]\n")
                out.extend(f"{sk} = {toml_value(sv)}\n" for sk, sv in sub.items())
    return "".join(out)


def frame_rate(scene):
    return scene.render.fps / scene.render.fps_base


def cloths_and_colliders(scene):
    objects = [o for o in scene.objects if o.type == "MESH"]
    cloths = [o for o in objects if o.weft.role == "CLOTH"]
    colliders = [o for o in objects if o.weft.role == "COLLIDER"]
    return cloths, colliders


def cloth_spec(obj, name, s, collider_names):
    w = obj.weft
    mesh = obj.data
    if len(mesh.polygons) == 0:
        raise ExportError(f"cloth `{obj.name}` has no faces")
    spec = {"name": name, "mesh": f"{name}.obj", "preset": w.preset}
    pins = []
    if w.pin_group:
        group = obj.vertex_groups.get(w.pin_group)
        if group is None:
            raise ExportError(f"cloth `{obj.name}`: no vertex group `{w.pin_group}` to pin")
        k = group.index
        pins = [v.index for v in mesh.vertices if any(g.group == k and g.weight > 0.0 for g in v.groups)]
    if w.pin_to is not None and pins:
        if w.pin_to.weft.role != "COLLIDER" or w.pin_to.name not in collider_names:
            raise ExportError(f"cloth `{obj.name}` is pinned to `{w.pin_to.name}`, which is not a weft collider in this scene")
        spec["pin"] = []
        spec["attach"] = [{"collider": collider_names[w.pin_to.name], "pin": pins}]
    else:
        spec["pin"] = pins
    if w.edge_length > 0.0:
        spec["edge_length"] = w.edge_length * s
    if w.self_collision:
        spec["self_collision"] = True
    material = {}
    for prop, key, _, _ in OVERRIDES:
        if getattr(w, "use_" + prop):
            value = getattr(w, prop)
            material[key] = value * s if key == "thickness" else value
    spec["material"] = material
    return spec


def rotation_vector(matrix3):
    """Blender rotation matrix → weft's axis × angle (radians) in weft's frame."""
    axis, angle = matrix3.to_quaternion().to_axis_angle()
    v = TO_WEFT @ (axis * angle)
    return [float(v.x), float(v.y), float(v.z)]


def collider_samples(scene, colliders, frames):
    """Each collider's world matrix at every frame of the range (its own animation, parents and
    constraints included), the current frame restored after."""
    current = scene.frame_current, scene.frame_subframe
    samples = {o.name: [] for o in colliders}
    if colliders:
        for f in frames:
            scene.frame_set(f)
            for o in colliders:
                samples[o.name].append(o.matrix_world.copy())
        scene.frame_set(current[0], subframe=current[1])
    return samples


DEFORMING = {"ARMATURE", "MESH_CACHE", "MESH_SEQUENCE_CACHE", "SURFACE_DEFORM", "MESH_DEFORM",
             "LATTICE", "CLOTH", "SOFT_BODY", "HOOK", "WAVE", "DISPLACE", "NODES"}


def deforms(obj):
    """Whether the collider's shape (not only its transform) may change over time."""
    keys = obj.data.shape_keys
    return (any(m.type in DEFORMING and m.show_viewport for m in obj.modifiers)
            or (keys is not None and keys.animation_data is not None))


def deforming_collider_spec(context, obj, name, s, frames, directory):
    """A deforming collider: its evaluated mesh in weft's world frame at the first frame as the
    OBJ, and at every frame as `NAME.pc2`, which weft plays as its `animation` (frame k of the
    range at k / fps s)."""
    scene = context.scene
    points, polygons = [], None
    for f in frames:
        scene.frame_set(f)
        evaluated = obj.evaluated_get(context.evaluated_depsgraph_get())
        mesh = evaluated.to_mesh()
        try:
            if polygons is None:
                if len(mesh.polygons) == 0:
                    raise ExportError(f"collider `{obj.name}` has no faces")
                polygons = [tuple(p.vertices) for p in mesh.polygons]
            elif len(mesh.vertices) != len(points[0]):
                raise ExportError(
                    f"collider `{obj.name}` has {len(mesh.vertices)} vertices at frame {f} and "
                    f"{len(points[0])} at the first: weft deforms a mesh that keeps its vertices")
            points.append(points_to_weft(mesh_points(mesh), obj.matrix_world, s))
        finally:
            evaluated.to_mesh_clear()
    scene.frame_set(frames[0])
    write_obj(os.path.join(directory, f"{name}.obj"), points[0], polygons, f"collider {obj.name}")
    write_pc2(os.path.join(directory, f"{name}.pc2"), np.array(points))
    w = obj.weft
    spec = {"name": name, "shape": "mesh", "mesh": f"{name}.obj", "animation": f"{name}.pc2"}
    if w.use_friction:
        spec["friction"] = w.friction
    spec["thickness"] = w.collider_thickness * s
    return spec


def collider_spec(obj, name, s, matrices, fps, depsgraph, directory):
    w = obj.weft
    first = matrices[0]
    location, rotation, scale = first.decompose()
    # The mesh in the object's frame with its scale applied; pose = rotation and translation.
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        if len(mesh.polygons) == 0:
            raise ExportError(f"collider `{obj.name}` has no faces")
        points = mesh_points(mesh) * np.array(scale)
        points = points @ (np.array(TO_WEFT) * s).T
        write_obj(os.path.join(directory, f"{name}.obj"), points,
                  [tuple(p.vertices) for p in mesh.polygons], f"collider {obj.name}")
    finally:
        evaluated.to_mesh_clear()

    def pose(m):
        t = TO_WEFT @ m.translation * s
        return [float(t.x), float(t.y), float(t.z)], rotation_vector(m.to_3x3().normalized())

    spec = {"name": name, "shape": "mesh", "mesh": f"{name}.obj"}
    spec["translation"], spec["rotation"] = pose(first)
    if w.use_friction:
        spec["friction"] = w.friction
    spec["thickness"] = w.collider_thickness * s
    moves = any(not _same(m, first) for m in matrices[1:])
    if moves:
        keys = []
        for k, m in enumerate(matrices):
            t, r = pose(m)
            keys.append({"time": k / fps, "translation": t, "rotation": r})
        spec["keys"] = keys
    return spec


def _same(a, b, tolerance=1e-9):
    return all(abs(a[i][j] - b[i][j]) <= tolerance for i in range(4) for j in range(4))


def write_scene(context, directory):
    """Writes `scene.toml` and every cloth's and collider's OBJ into `directory`; returns the
    scene file's path, per cloth (object name, weft name, world matrix at the first frame), and
    warnings for the user."""
    scene = context.scene
    settings = scene.weft
    s = unit_scale(scene)
    cloths, colliders = cloths_and_colliders(scene)
    if not cloths:
        raise ExportError("no object is a weft cloth: set one in Physics ▸ weft Cloth")
    start, end = scene.frame_start, scene.frame_end
    if end <= start:
        raise ExportError(f"the frame range {start}–{end} holds no frame to bake")
    fps = frame_rate(scene)
    warnings = []
    os.makedirs(directory, exist_ok=True)
    taken = set()
    # Colliders' names first: a cloth pinned to one names it.
    collider_names = {o.name: file_name(o.name, taken) for o in colliders}
    # Frame 0 of the bake (the rest pose) is the first frame of the range.
    current = scene.frame_current, scene.frame_subframe
    scene.frame_set(start)
    try:
        depsgraph = context.evaluated_depsgraph_get()
        written = []
        cloth_specs = []
        for obj in cloths:
            name = file_name(obj.name, taken)
            spec = cloth_spec(obj, name, s, collider_names)
            points = points_to_weft(mesh_points(obj.data), obj.matrix_world, s)
            write_obj(os.path.join(directory, f"{name}.obj"), points,
                      [tuple(p.vertices) for p in obj.data.polygons], f"cloth {obj.name}")
            cloth_specs.append(spec)
            written.append((obj.name, name, obj.matrix_world.copy()))
        samples = collider_samples(scene, colliders, range(start, end + 1))
        scene.frame_set(start)
        depsgraph = context.evaluated_depsgraph_get()
        collider_specs = [
            deforming_collider_spec(context, o, collider_names[o.name], s, range(start, end + 1), directory)
            if deforms(o) else
            collider_spec(o, collider_names[o.name], s, samples[o.name], fps, depsgraph, directory)
            for o in colliders
        ]
    finally:
        scene.frame_set(current[0], subframe=current[1])
    gravity = TO_WEFT @ scene.gravity * s if scene.use_gravity else (0.0, 0.0, 0.0)
    top = {
        "frames": end - start,
        "fps": float(fps),
        "gravity": [float(gravity[0]), float(gravity[1]), float(gravity[2])],
    }
    solver = {}
    if settings.method != "DEFAULT":
        solver["method"] = settings.method.lower().replace("_", "-")
    if settings.substeps > 0:
        solver["substeps"] = settings.substeps
    if settings.max_halvings >= 0:
        solver["max_halvings"] = settings.max_halvings
    if settings.linearise_at != "DEFAULT":
        solver["linearise_at"] = settings.linearise_at.lower()
    tables = {"output": {"formats": ["pc2"], "up": "z", "scale": 1.0 / s}}
    if solver:
        tables = {"solver": solver, **tables}
    text = "# Written by the weft Blender extension; bake with `weft bake scene.toml`.\n"
    text += toml_document(top, tables, {"cloth": cloth_specs, "collider": collider_specs})
    path = os.path.join(directory, "scene.toml")
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    return path, written, warnings


def read_pc2(path):
    """A PC2 file as (samples, vertices, 3) float32, with its header checked."""
    with open(path, "rb") as f:
        header = f.read(32)
        if len(header) < 32:
            raise ExportError(f"{path} is not a PC2 cache (too short)")
        magic, version, vertices, start, rate, samples = struct.unpack("<12siiffi", header)
        if magic != b"POINTCACHE2\0":
            raise ExportError(f"{path} is not a PC2 cache")
        data = np.fromfile(f, dtype="<f4", count=samples * vertices * 3)
    if data.size != samples * vertices * 3:
        raise ExportError(f"{path} holds fewer samples than its header says")
    return data.reshape(samples, vertices, 3), start, rate


def write_pc2(path, frames, start=0.0, rate=1.0):
    """(samples, vertices, 3) as a PC2 file, atomically (a temporary name, then renamed)."""
    samples, vertices, _ = frames.shape
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<12siiffi", b"POINTCACHE2\0", 1, vertices, start, rate, samples))
        frames.astype("<f4").tofile(f)
    os.replace(tmp, path)


def to_object_space(world_pc2, local_pc2, matrix_world):
    """The world-space cache `world_pc2` (Blender units) in the object's space under
    `matrix_world`, written to `local_pc2`."""
    frames, start, rate = read_pc2(world_pc2)
    inverse = matrix_world.inverted()
    m = np.array(inverse.to_3x3(), dtype=np.float64)
    t = np.array(inverse.translation, dtype=np.float64)
    write_pc2(local_pc2, frames.astype(np.float64) @ m.T + t, start, rate)
