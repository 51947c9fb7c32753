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


def _imports_from_twin():
    """(importing file, module, name) for every ``from twin.X import name`` in the package."""
    import ast

    for path in (ROOT / "twin").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("twin.") and node.level == 0:
                for alias in node.names:
                    yield path.relative_to(ROOT), node.module, alias.name


def test_all_lists_every_public_name_other_modules_import():
    import importlib.util

    missing = []
    for path, module, name in _imports_from_twin():
        mod = importlib.import_module(module)
        is_submodule = hasattr(mod, "__path__") and importlib.util.find_spec(f"{module}.{name}") is not None
        if name.startswith("_") or is_submodule:
            continue  # a private helper, or a submodule of a package
        if name not in getattr(mod, "__all__", ()):
            missing.append(f"{path}: {module}.{name}")
    assert not missing, "names imported from a module but missing from its __all__:\n" + "\n".join(sorted(set(missing)))
