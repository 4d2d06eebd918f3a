"""Write an example asset for ``turntable.py --blend ... --object Suzanne``: a .blend that is not the shader ball.

    python scripts/examples/lookdev_asset.py [out/examples/lookdev_asset.blend]

It holds ``Suzanne`` (Blender's monkey, 1.6 m wide, subdivided twice, smooth, off the origin so the
stage is seen to build itself under it) and a camera ``ShotCam`` aimed at it. Made by code so the
repository carries no binary asset.
"""

import os
import sys

import bpy
from mathutils import Vector

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main(path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_monkey_add(size=1.2, location=(2.0, 1.0, 0.6), rotation=(0.35, 0.0, 0.0))
    monkey = bpy.context.active_object
    monkey.name = "Suzanne"
    monkey.modifiers.new("subdivision", "SUBSURF").levels = 2
    monkey.modifiers["subdivision"].render_levels = 2
    for poly in monkey.data.polygons:
        poly.use_smooth = True
    cam = bpy.data.objects.new("ShotCam", bpy.data.cameras.new("ShotCam"))
    bpy.context.scene.collection.objects.link(cam)
    cam.location = (3.2, -3.4, 1.5)
    cam.rotation_euler = (Vector((2.0, 1.0, 0.6)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    cam.data.lens = 40.0
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path))
    print(path)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(args[0] if args else os.path.join(REPO, "out", "examples", "lookdev_asset.blend"))
