"""Shared fixtures. Unit tests never import bpy; bpy/render tests get a
freshly reset Blender with the add-on registered."""

import os
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for _folder in (os.path.join(ROOT, "addon"), os.path.join(ROOT, "lab")):
    if _folder not in sys.path:
        sys.path.insert(0, _folder)


def pytest_collection_modifyitems(items):
    for item in items:
        if not any(item.iter_markers(name=m) for m in ("unit", "bpy", "render")):
            raise pytest.UsageError(f"{item.nodeid}: mark the test unit, bpy or render (tests/conftest.py)")


@pytest.fixture(scope="session")
def _addon():
    import bpy

    import lama_layers
    from lama_layers.blender import registration

    lama_layers.register()
    yield bpy
    if registration.is_registered():
        lama_layers.unregister()


@pytest.fixture
def blender(_addon):
    """bpy, reset to an empty factory scene, with the add-on registered."""
    bpy = _addon
    bpy.ops.wm.read_factory_settings(use_empty=True)
    from lama_layers.blender import registration

    if not registration.is_registered():
        registration.register()
    yield bpy


@pytest.fixture
def scene(blender):
    return blender.context.scene


@pytest.fixture
def tmp_exr(tmp_path):
    counter = iter(range(10_000))
    return lambda name="r": str(tmp_path / f"{name}_{next(counter)}.exr")

