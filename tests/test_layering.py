"""The layers point down: models ← envs ← controllers ← scripts, and physics ← design inside models.

Every import in the package (module level or inside a function) is read from the source with
``ast``; an import of a higher layer fails the test with the file, the line and the module.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAYERS = {"models": 0, "envs": 1, "controllers": 2, "scripts": 3}
"""The package's layers, lowest first: a module may import its own layer and those below."""


def _layer(module: str) -> tuple[int, str] | None:
    """(layer, sub-layer) of a ``softventricle...`` module path, or None for anything else."""
    parts = module.split(".")
    if parts[0] != "softventricle" or len(parts) < 2 or parts[1] not in LAYERS:
        return None
    sub = parts[2] if parts[1] == "models" and len(parts) > 2 else ""
    return LAYERS[parts[1]], sub


def _imports(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module
            for alias in node.names:  # `from softventricle.models import design` imports a subpackage
                yield node.lineno, f"{node.module}.{alias.name}"


def _sources():
    for layer in LAYERS:
        yield from sorted((ROOT / layer).rglob("*.py"))


def test_every_source_is_in_a_layer():
    files = list(_sources())
    assert len(files) > 50
    assert all(f.relative_to(ROOT).parts[0] in LAYERS for f in files)


@pytest.mark.parametrize("path", list(_sources()), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_point_down(path):
    rel = path.relative_to(ROOT)
    own = _layer("softventricle." + ".".join(rel.with_suffix("").parts))
    assert own is not None
    bad = []
    for line, module in _imports(path):
        other = _layer(module)
        if other is None:
            continue
        if other[0] > own[0]:
            bad.append(f"{rel}:{line} imports {module} (a higher layer)")
        elif other[0] == own[0] == 0 and own[1] == "physics" and other[1] == "design":
            bad.append(f"{rel}:{line} imports {module}: the physics must not depend on the design framework")
    assert not bad, "\n".join(bad)


def test_the_physics_and_the_design_framework_are_separate_subpackages():
    for sub in ("physics", "design"):
        assert (ROOT / "models" / sub / "__init__.py").is_file()
    loose = sorted(p.name for p in (ROOT / "models").glob("*.py") if p.name != "__init__.py")
    assert loose == ["datafiles.py"], loose  # the one module both use: the CSV reader and atomic writes


def _from_imports(path: Path):
    """(line, module, name) of every ``from softventricle... import name`` in a source."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                and node.module.startswith("softventricle"):
            for alias in node.names:
                yield node.lineno, node.module, alias.name


@pytest.mark.parametrize("path", list(_sources()), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_imported_name_exists(path):
    """An import inside a function runs only when it is called: a name that moved must fail here."""
    import importlib

    missing = []
    for line, module, name in _from_imports(path):
        mod = importlib.import_module(module)
        if not hasattr(mod, name):
            try:
                importlib.import_module(f"{module}.{name}")
            except ModuleNotFoundError:
                missing.append(f"{path.relative_to(ROOT)}:{line}: {module} has no {name}")
    assert not missing, "\n".join(missing)
