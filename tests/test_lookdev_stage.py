"""The lookdev stage round an asset from a .blend: its size and place kept, the stage scaled to it, the
camera keeping it and the references in view at every angle of the spin; camera and HDRI options
(issue 13). bpy, no rendering."""

import math

import numpy as np
import pytest

from lama_lab import lookdev_plan as plan


def _make_blend(bpy, path, size, location):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.mesh.primitive_monkey_add(size=size, location=location)
    monkey = bpy.context.active_object
    monkey.name = "Asset"
    monkey.rotation_euler = (0.3, 0.0, 0.7)
    monkey.modifiers.new("subsurf", "SUBSURF").levels = 1
    cam = bpy.data.objects.new("ShotCam", bpy.data.cameras.new("ShotCam"))
    bpy.context.scene.collection.objects.link(cam)
    cam.location = (location[0], location[1] - 6 * size, location[2] + size)
    lamp = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    bpy.context.scene.collection.objects.link(lamp)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    matrix = np.array(monkey.matrix_world)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return matrix


def _dg(scene):
    from lama_lab import lookdev_stage  # imports bpy: only inside tests of the bpy tier

    return lookdev_stage._depsgraph(scene)


def _stage(bpy, **look):
    from lama_lab import lookdev_stage

    scene = bpy.data.scenes.new("stage")
    scene.render.resolution_x = scene.render.resolution_y = 64
    return lookdev_stage.build_stage(scene, look=lookdev_stage.Look(**look))


def _in_view(bpy, stage, objects):
    """Whether every bounding-box corner of ``objects`` projects inside the frame (evaluated)."""
    from bpy_extras.object_utils import world_to_camera_view
    from mathutils import Vector

    dg = _dg(stage.scene)
    dg.update()
    cam = stage.camera.evaluated_get(dg)
    for obj in objects:
        ev = obj.evaluated_get(dg)
        for corner in ev.bound_box:
            p = world_to_camera_view(stage.scene, cam, ev.matrix_world @ Vector(corner))
            if not (0.0 <= p.x <= 1.0 and 0.0 <= p.y <= 1.0 and p.z > 0):
                return False
    return True


@pytest.mark.bpy
@pytest.mark.parametrize("size, location", [(0.02, (0.5, -0.2, 3.0)), (2.0, (3.0, 1.0, 0.5)), (80.0, (-200, 50, 0))])
def test_01_asset_keeps_its_size_and_place_and_stays_in_view(blender, tmp_path, size, location):
    bpy = blender
    path = tmp_path / "asset.blend"
    matrix = _make_blend(bpy, path, size, location)
    stage = _stage(bpy, blend=str(path), object_name="Asset")
    dg = _dg(stage.scene)
    dg.update()
    assert np.allclose(np.array(stage.subject.evaluated_get(dg).matrix_world), matrix, atol=1e-5 * size)
    assert stage.scale == pytest.approx(size / 2 * 1.36 / 0.5, rel=0.25)  # the monkey's half width over the ball's
    refs = [bpy.data.objects[n] for n in ("lama_grey_18", "lama_chrome", "lama_colour_chart")]
    for k in range(8):
        stage.spin(2 * math.pi * k / 8)
        assert _in_view(bpy, stage, [stage.subject, *refs]), f"spin step {k}"
    # The stage stands under the asset: the pedestal's top touches the asset's lowest point.
    ev = stage.subject.evaluated_get(dg)
    from mathutils import Vector

    lowest = min((ev.matrix_world @ Vector(c)).z for c in ev.bound_box)
    top = max((bpy.data.objects["lama_pedestal"].evaluated_get(dg).matrix_world @ Vector(c)).z
              for c in bpy.data.objects["lama_pedestal"].bound_box)
    assert top == pytest.approx(lowest, abs=1e-4 * size)
    assert bpy.data.lights[".lama_lookdev_key"].energy == pytest.approx(350.0 * stage.scale ** 2)


@pytest.mark.bpy
def test_02_camera_options_and_a_camera_from_the_blend(blender, tmp_path):
    bpy = blender
    path = tmp_path / "asset.blend"
    _make_blend(bpy, path, 1.0, (0.0, 0.0, 0.0))
    stage = _stage(bpy, camera=plan.CameraChoice(elevation=30.0, focal=85.0))
    cam = stage.camera
    assert cam.data.lens == 85.0
    from mathutils import Vector

    forward = np.array(cam.rotation_euler.to_matrix() @ Vector((0, 0, -1)))
    assert math.degrees(math.asin(-forward[2])) == pytest.approx(30.0, abs=1e-4)
    assert _in_view(bpy, stage, [stage.subject])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    stage = _stage(bpy, blend=str(path), object_name="Asset", camera=plan.CameraChoice(name="ShotCam"))
    assert stage.scene.camera.name == "ShotCam" and tuple(stage.scene.camera.location) == pytest.approx((0, -6, 1))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    with pytest.raises(plan.InputError, match="is a light; this needs a mesh"):
        _stage(bpy, blend=str(path), object_name="Lamp")
    with pytest.raises(plan.InputError, match="no object named 'Nope'; it has"):
        _stage(bpy, blend=str(path), object_name="Nope")


@pytest.mark.bpy
def test_03_hdri_world_rotation_strength_and_light_spin(blender):
    bpy = blender
    path, _ = plan.resolve_hdri("forest")
    stage = _stage(bpy, hdri=path, hdri_rotation=30.0, hdri_strength=2.5)
    nodes = stage.scene.world.node_tree.nodes
    env = next(n for n in nodes if n.bl_idname == "ShaderNodeTexEnvironment")
    assert env.image.filepath == path and env.image.size[0] > 0
    assert next(n for n in nodes if n.bl_idname == "ShaderNodeBackground").inputs["Strength"].default_value == 2.5
    assert stage.world_mapping.inputs["Rotation"].default_value[2] == pytest.approx(-math.radians(30.0))
    stage.spin(math.pi / 2, "light")
    assert stage.world_mapping.inputs["Rotation"].default_value[2] == pytest.approx(-math.radians(120.0))
    assert tuple(stage.pivot.rotation_euler) == (0.0, 0.0, 0.0)
    assert ".lama_lookdev_key" not in bpy.data.lights  # the HDRI is the light
