"""ruff (lint) is part of the suite, so CI keeps the code clean."""

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.unit
def test_01_ruff_check_is_clean():
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "addon", "lab", "scripts", "tests"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
