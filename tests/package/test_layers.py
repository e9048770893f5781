"""The documented import order (docs/ARCHITECTURE.md, "Layers"): no module imports a higher layer.

Every ``import`` and ``from ... import`` of every module under ``src/spectralmesh`` is read from its
source (those inside functions too: a deferred import is still a dependency), each module is
placed in its layer by :data:`LAYERS` (the longest matching prefix wins), and an import of a module
whose layer comes later fails the test, naming both. Only ``__version__`` may be taken from the
package root (the root itself re-exports the public API from the top). The product never imports
the research harness or the docs tooling (``research``, ``tools``).
"""
from __future__ import annotations

import ast
from pathlib import Path

import spectralmesh

SRC = Path(spectralmesh.__file__).parent

#: the layers, lowest first; a module is in the layer of its longest prefix listed
LAYERS: list[tuple[str, ...]] = [
    ("errors", "registry", "cpus", "linalg"),  # no spectralmesh imports: exceptions, registries, core count, PCA
    ("io",),
    ("cache", "provenance"),
    ("geometry",),
    ("data",),  # registered sets, splits, ICT sources: arrays and files only
    ("spectral",),
    # the generators whose detail is filtered on the spectral basis, and the sets built on them
    ("data.detail", "data.ict_multi", "data.articulated", "data.creases", "data.factor_sets"),
    ("representations",),
    ("features", "prepared", "prepare"),
    ("nn",),
    ("train",),
    ("metrics",),
    ("render", "report"),
    ("apps",),
    ("eval",),
    ("workflows", "studio"),
    ("bench",),
    ("cli", "__main__"),
]


def layer_of(module: str) -> int:
    """The index in :data:`LAYERS` of ``spectralmesh.<module>`` (its longest listed prefix)."""
    best, where = -1, None
    for i, names in enumerate(LAYERS):
        for n in names:
            if (module == n or module.startswith(n + ".")) and len(n) > best:
                best, where = len(n), i
    if where is None:
        raise AssertionError(f"spectralmesh.{module} is in no layer of tests/package/test_layers.py")
    return where


def imports_of(path: Path, module: str) -> list[tuple[str, list[str], int]]:
    """(imported module relative to the package, the names taken, line) of every import in a file."""
    pkg = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".") if pkg else []
                base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
                target = ".".join(base + ([node.module] if node.module else []))
            elif (node.module or "").split(".")[0] in ("spectralmesh", "research", "tools"):
                target = node.module.removeprefix("spectralmesh").lstrip(".") if node.module.startswith(
                    "spectralmesh") else "!" + node.module
            else:
                continue
            out.append((target, [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            for a in node.names:
                root = a.name.split(".")[0]
                if root == "spectralmesh":
                    out.append((a.name.removeprefix("spectralmesh").lstrip("."), [], node.lineno))
                elif root in ("research", "tools"):
                    out.append(("!" + a.name, [], node.lineno))
    return out


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).with_suffix("")
        parts = list(rel.parts[:-1]) if rel.name == "__init__" else list(rel.parts)
        yield path, ".".join(parts)


def violations() -> list[str]:
    bad = []
    for path, module in _modules():
        if not module:  # the package root: it gathers the public API
            continue
        mine = layer_of(module)
        for target, names, line in imports_of(path, module):
            where = f"src/spectralmesh/{path.relative_to(SRC)}:{line}"
            if target.startswith("!"):
                bad.append(f"{where}: the product imports {target[1:]} (research harness / docs tooling)")
            elif target == "":
                if set(names) - {"__version__"}:
                    bad.append(f"{where}: takes {', '.join(names)} from the package root")
            elif layer_of(target) > mine:
                bad.append(f"{where}: spectralmesh.{module} (layer {mine}) imports spectralmesh.{target} "
                           f"(layer {layer_of(target)})")
    return bad


def test_no_module_imports_a_higher_layer():
    bad = violations()
    assert not bad, "\n".join(bad)


def test_the_check_catches_an_upward_import(tmp_path):
    """Negative control: the scan sees a deferred import inside a function, and the order ranks it."""
    f = tmp_path / "x.py"
    f.write_text("def g():\n    from ..train.loop import train\n    return train\n")
    (target, names, line), = imports_of(f, "nn.x")
    assert (target, names, line) == ("train.loop", ["train"], 2)
    assert layer_of(target) > layer_of("nn.x")
    assert layer_of("data.ict_multi") > layer_of("spectral") > layer_of("data.meshset")
