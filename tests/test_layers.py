"""The package's layers, checked from the imports (an AST walk, imports inside functions included).

Layers from the bottom: core < robots < storage < engine, analysis < plots < studies < cli. A module imports only
its own layer or lower ones; the studies reach the engine and the storage only through their public surfaces
(`mjxsweep.engine`, `mjxsweep.storage`: the names exported by their `__init__`)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mjxsweep"
LAYERS = {"core": 0, "models": 0, "robots": 1, "storage": 2, "engine": 3, "analysis": 3, "plots": 4, "studies": 5,
          "cli": 6}
PUBLIC_ONLY = {"studies": ("engine", "storage")}  # layer -> layers it may use only through their __init__


def _modules() -> dict[str, Path]:
    return {".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts).removesuffix(".__init__"): p
            for p in PACKAGE.rglob("*.py")}


def _imports(name: str, path: Path) -> set[str]:
    """Absolute names of the mjxsweep modules (or packages) that `path` imports."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("mjxsweep")}
        elif isinstance(node, ast.ImportFrom):
            base = (here[: len(here) - node.level + 1] if node.level else []) + (node.module or "").split(".")
            base = [b for b in base if b]
            mod = ".".join(base)
            if not mod.startswith("mjxsweep"):
                continue
            modules = _modules()
            subs = {f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in modules}
            found |= subs or {mod}
            if subs and len(subs) < len(node.names):
                found.add(mod)
    return found


def _layer(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


EDGES = [(name, target) for name, path in sorted(_modules().items()) for target in sorted(_imports(name, path))]


def test_every_module_is_in_a_layer():
    loose = [n for n in _modules() if n != "mjxsweep" and n != "mjxsweep.__main__" and _layer(n) is None]
    assert not loose, f"modules outside the layer subpackages: {loose}"


@pytest.mark.parametrize("layer", sorted(LAYERS))
def test_lower_layers_never_import_higher_ones(layer):
    bad = [(a, b) for a, b in EDGES if _layer(a) == layer and b != "mjxsweep" and _layer(b) is not None
           and LAYERS[_layer(b)] > LAYERS[layer]]
    assert not bad, f"{layer} imports a higher layer: {bad}"


def test_studies_use_only_the_public_engine_and_storage():
    bad = [(a, b) for a, b in EDGES if _layer(a) in PUBLIC_ONLY and _layer(b) in PUBLIC_ONLY[_layer(a)]
           and b != f"mjxsweep.{_layer(b)}"]
    assert not bad, f"studies reaching past the public engine or storage: {bad}"


def test_no_module_picks_a_matplotlib_backend_or_uses_pyplot():
    """Plots draw on a matplotlib Figure; choosing a backend (or pyplot's global state) is the caller's business."""
    bad = []
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import) and any(a.name == "matplotlib.pyplot" for a in node.names):
                bad.append((name, "import matplotlib.pyplot"))
            elif isinstance(node, ast.ImportFrom) and node.module == "matplotlib" and any(
                    a.name == "pyplot" for a in node.names):
                bad.append((name, "from matplotlib import pyplot"))
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "use" \
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == "matplotlib":
                bad.append((name, "matplotlib.use"))
    assert not bad, bad
