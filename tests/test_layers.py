"""The import contract: the packages are layers, each importing only those below it.

The contract is written in pyproject.toml ([tool.importlinter]); import-linter checks every
import statement of the package, function-level ones included.
"""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_import_contract_holds():
    lint = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run([str(lint), "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 broken" in proc.stdout


def test_every_layer_is_a_package_with_a_docstring():
    import importlib

    for name in ("model", "sim", "protocol", "infra", "hardware", "service", "io", "viewer", "bench", "cli", "assets"):
        module = importlib.import_module(f"twin.{name}")
        assert module.__doc__ and len(module.__doc__.strip()) > 40, name
