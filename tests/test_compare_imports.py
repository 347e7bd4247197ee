"""Every compare module imports on its own, in a fresh interpreter (no import-order cycles),
and the CLI module stays light (no rerun, numba or OpenCV at import)."""

import subprocess
import sys

import pytest

MODULES = ["occupancy", "steady", "metrics", "motion", "observe", "replay"]  # the ones that import each other


@pytest.mark.parametrize("name", MODULES)
def test_module_imports_first(name):
    run = subprocess.run([sys.executable, "-c", f"import compare.{name}"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr


def test_cli_module_is_light():
    code = "import sys, compare.cli; print(sorted(m for m in ('rerun', 'numba', 'cv2', 'matplotlib') if m in sys.modules))"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and run.stdout.strip() == "[]", run.stdout + run.stderr
