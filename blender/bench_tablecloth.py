# SPDX-License-Identifier: GPL-3.0-or-later
"""The extension's own overhead: the tablecloth (2.4 m square cloth 25 cm above a 1.8 m round
table, 100 frames at 25 fps) baked through `bpy.ops.weft.bake()` in headless Blender, against the
same scene file baked from the command line.

    BPY_PYTHON blender/bench_tablecloth.py WEFT_BINARY EXTENSION_ZIP [N]    # N: subdivisions (80)
"""
import os
import subprocess
import sys
import tempfile
import time

weft, extension = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
n = int(sys.argv[3]) if len(sys.argv) > 3 else 80
scratch = tempfile.mkdtemp(prefix="weft-bench-")
os.environ["BLENDER_USER_RESOURCES"] = os.path.join(scratch, "user")
import bpy  # noqa: E402

bpy.ops.extensions.package_install_files(filepath=extension, repo="user_default",
                                         enable_on_install=True)
bpy.context.preferences.addons["bl_ext.user_default.weft_cloth"].preferences.weft_path = weft
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(scratch, "tablecloth.blend"))
for obj in list(bpy.data.objects):
    bpy.data.objects.remove(obj)
scene = bpy.context.scene
scene.render.fps, scene.frame_start, scene.frame_end = 25, 0, 100
# weft's demo: tablecloth at y = 1.1 m (Blender z), table top at 0.9 m.
bpy.ops.mesh.primitive_grid_add(x_subdivisions=n, y_subdivisions=n, size=2.4, location=(0, 0, 1.1))
cloth = bpy.context.active_object
cloth.weft.role = "CLOTH"
bpy.ops.mesh.primitive_cylinder_add(vertices=64, radius=0.9, depth=0.1, location=(0, 0, 0.85))
table = bpy.context.active_object
table.weft.role = "COLLIDER"
table.weft.use_friction, table.weft.friction = True, 0.8
addon = sys.modules["bl_ext.user_default.weft_cloth"]
started = time.monotonic()
bake = addon.Bake(bpy.context)
bake.job.wait()
bake.finish(bpy.context)
through_blender = time.monotonic() - started
scene_file = bpy.path.abspath("//weft_cache/scene.toml")
started = time.monotonic()
subprocess.run([weft, "bake", scene_file, "-o", os.path.join(scratch, "cli"), "--progress", "none"],
               check=True, capture_output=True)
command_line = time.monotonic() - started
print(f"N = {n} ({len(cloth.data.vertices)} vertices), 100 frames: Bake to modifier "
      f"{through_blender:.2f} s, the same scene from the command line {command_line:.2f} s, "
      f"overhead {through_blender - command_line:+.2f} s; inside the bake: writing the scene "
      f"{bake.timings['export']:.2f} s, weft {bake.timings['weft']:.2f} s, placing the caches "
      f"{bake.timings['place']:.2f} s")
