# SPDX-License-Identifier: GPL-3.0-or-later
"""Builds the weft cloth extension's zip for Blender's Install from Disk (4.2 and later).

    python3 blender/package.py [-o DIR]      # writes DIR/weft_cloth-VERSION.zip (default: dist/)

The zip holds `blender_manifest.toml` and the add-on's modules at its root, as Blender's own
`blender --command extension build` lays it out. Needs Python 3.11 or later (tomllib).
"""
import argparse
import os
import sys
import tomllib
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.join(HERE, "weft_cloth")


def build(output):
    with open(os.path.join(SOURCE, "blender_manifest.toml"), "rb") as f:
        manifest = tomllib.load(f)
    os.makedirs(output, exist_ok=True)
    path = os.path.join(output, f"{manifest['id']}-{manifest['version']}.zip")
    tmp = path + ".tmp"
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(os.listdir(SOURCE)):
            if name.endswith((".toml", ".py")) or name == "LICENSE":
                z.write(os.path.join(SOURCE, name), name)
    os.replace(tmp, path)
    return path


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=os.path.join(os.path.dirname(HERE), "dist"))
    print(build(parser.parse_args().output))
    sys.exit(0)
