# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender's own cloth on weft's tablecloth, timed for the side-by-side ratio of issue 16: a
2.4 m square grid of N × N quads 20 cm above a 1.8 m round table (a 64-sided cylinder, friction
0.8), 100 frames at 25 fps, Blender's cotton preset, quality (steps a frame) as given.

    BPY_PYTHON blender/bench_blender_cloth.py [N] [QUALITY] [MASS]

N: subdivisions (80); QUALITY: 5; MASS: kg a vertex, the preset's 0.3 unless given. (weft's
cotton, 0.15 kg/m² shared by the vertices, is 0.5 g a vertex at N = 40: in Blender 5.0.1 that
cloth only translates, unstretched, so it cannot be timed.)

Prints one JSON line: wall seconds of the 100 simulated frames, the peak and final stretch strain
of the grid's edges, and the largest speed at the last frame.
"""
import json
import sys
import time

import bpy
import numpy as np

n = int(sys.argv[1]) if len(sys.argv) > 1 else 80
quality = int(sys.argv[2]) if len(sys.argv) > 2 else 5
mass = float(sys.argv[3]) if len(sys.argv) > 3 else 0.3
size, frames, fps = 2.4, 100, 25

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = fps
scene.frame_start, scene.frame_end = 1, frames + 1
bpy.ops.mesh.primitive_grid_add(x_subdivisions=n, y_subdivisions=n, size=size,
                                location=(0, 0, 1.1))
cloth = bpy.context.active_object
bpy.ops.mesh.primitive_cylinder_add(vertices=64, radius=0.9, depth=0.1, location=(0, 0, 0.85))
table = bpy.context.active_object
table.modifiers.new("Collision", "COLLISION")
table.collision.cloth_friction = 0.8
modifier = cloth.modifiers.new("Cloth", "CLOTH")
s = modifier.settings
# Blender's "Cotton" preset (scripts/presets/cloth/Cotton.py; the rest at Blender's defaults).
s.quality = quality
s.mass = mass
s.tension_stiffness = s.compression_stiffness = s.shear_stiffness = 15.0
s.bending_stiffness = 0.5
s.tension_damping = s.compression_damping = s.shear_damping = 5.0
s.air_damping = 1.0
modifier.point_cache.frame_start, modifier.point_cache.frame_end = 1, frames + 1

# The grid's quad edges (not its diagonals: Blender's grid has none) and their rest lengths.
mesh = cloth.data
edges = np.empty(2 * len(mesh.edges), dtype=np.int64)
mesh.edges.foreach_get("vertices", edges)
edges = edges.reshape(-1, 2)
rest = np.empty(3 * len(mesh.vertices))
mesh.vertices.foreach_get("co", rest)
rest = rest.reshape(-1, 3)
rest_length = np.linalg.norm(rest[edges[:, 0]] - rest[edges[:, 1]], axis=1)


def positions():
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = cloth.evaluated_get(depsgraph)
    m = evaluated.to_mesh()
    co = np.empty(3 * len(m.vertices))
    m.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    return co.reshape(-1, 3)


scene.frame_set(1)
simulated = peak = 0.0
previous = x = positions()
for frame in range(2, frames + 2):
    started = time.monotonic()
    scene.frame_set(frame)
    simulated += time.monotonic() - started
    previous, x = x, positions()
    strain = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1) / rest_length - 1.0
    peak = max(peak, float(strain.max()))
speed = float(np.linalg.norm(x - previous, axis=1).max() * fps)
print(json.dumps({"solver": "blender", "subdivisions": n, "vertices": len(mesh.vertices),
                  "quality": quality, "mass": mass, "frames": frames, "wall_s": simulated,
                  "max_strain": peak, "final_strain": float(strain.max()),
                  "final_max_speed": speed}))
