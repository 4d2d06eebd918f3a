"""Small helpers shared by test files (fixtures live in conftest.py)."""

import importlib.util
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def import_script(name):
    """Import ``scripts/<name>.py`` as a module (scripts are thin CLIs over the package)."""
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "scripts", f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
