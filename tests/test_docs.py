"""The README's generated parts are current, and documents the code cites exist in the repository."""

import os
import re

import pytest

from .helpers import import_script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.unit
def test_01_readme_lists_the_node_inputs_as_nodedefs_define_them():
    gen = import_script("gen_docs")
    text = open(gen.README, encoding="utf-8").read()
    assert "<!-- generated:inputs -->" in text
    assert gen.render(text) == text, "run `python scripts/gen_docs.py`"


@pytest.mark.unit
def test_02_no_reference_points_outside_the_repository():
    cited = re.compile(r"(\.\./shared/|DESIGN\.md|LAYERING_PHYSICS\.md|CONVENTIONS\.md)")
    bad = []
    for folder in ("addon", "lab", "scripts", "tests"):
        for dirpath, _dirs, files in os.walk(os.path.join(ROOT, folder)):
            for name in files:
                if name.endswith((".py", ".osl", ".h")) and name != "test_docs.py":
                    path = os.path.join(dirpath, name)
                    for i, line in enumerate(open(path, encoding="utf-8"), 1):
                        if cited.search(line):
                            bad.append(f"{os.path.relpath(path, ROOT)}:{i}: {line.strip()}")
    assert not bad, "cite docs/ instead:\n" + "\n".join(bad)
