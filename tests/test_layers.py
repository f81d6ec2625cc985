"""The package's layers (docs/architecture.md): no module imports from a layer above its own,
no two modules import each other, and the code map names every module of the tree.

Imports are read from the source (every ``import`` and ``from ... import``, also those inside
functions), so a lazy import up the layers counts as one.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from tests.support.paths import ROOT

TWIN = ROOT / "twin"

#: Package (or top-level module) -> its layer, bottom up. A module may import its own layer
#: and those below.
LAYERS = {
    "twin.physics": 0,
    "twin.contract": 1,
    "twin.recording": 2,
    "twin.bus": 2,
    "twin.service": 3,
    "twin.services": 4,
    "twin.coordinator": 5,
    "twin.viewers": 6,
    "twin.devices": 6,
    "twin.campaign": 7,
    "twin.analysis": 7,
    "twin.commands": 8,
}
#: Modules outside the layers: the version and the packages that only hold data files.
FREE = {"twin", "twin.scenarios", "twin.campaign.packaged"}
GENERATED = re.compile(r"_pb2\.pyi?$")


def modules() -> dict[str, Path]:
    """Every module of the package, by dotted name."""
    out = {}
    for path in sorted(TWIN.rglob("*.py")):
        if GENERATED.search(path.name):
            continue
        rel = path.relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = path
    return out


def layer(module: str) -> int | None:
    """The layer of a module (None: outside the layers)."""
    for pkg, rank in LAYERS.items():
        if module == pkg or module.startswith(pkg + "."):
            return rank
    return None


def imports(path: Path, module: str) -> set[str]:
    """The twin modules ``path`` imports (a name imported from a package counts as its
    submodule when there is one)."""
    known = modules()
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("twin"))
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if not node.module.startswith("twin"):
                continue
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in known else node.module)
    out.discard(module)
    return out


def test_every_module_is_in_a_layer() -> None:
    outside = [m for m in modules() if layer(m) is None and m not in FREE]
    assert not outside, f"modules in no layer (add them to LAYERS and the map): {outside}"


def test_no_module_imports_from_a_layer_above_its_own() -> None:
    upward = []
    for module, path in modules().items():
        mine = layer(module)
        if mine is None:
            continue
        for dep in imports(path, module):
            theirs = layer(dep)
            if theirs is not None and theirs > mine:
                upward.append(f"{module} ({mine}) imports {dep} ({theirs})")
    assert not upward, "\n".join(upward)


def test_no_two_modules_import_each_other() -> None:
    graph = {m: imports(p, m) for m, p in modules().items()}
    circles = sorted(
        f"{a} <-> {b}" for a, deps in graph.items() for b in deps if a < b and a in graph.get(b, ())
    )
    assert not circles, circles


def map_text() -> str:
    text = (ROOT / "docs" / "architecture.md").read_text()
    start = text.index("## Map of the code")
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]


def test_the_code_map_names_every_module_and_nothing_else() -> None:
    text = map_text()
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    named = set(re.findall(r"`((?:twin|tests|bench|kit|examples|scripts|schemas)/[^`]*)`", text))
    missing = [p for p in named if not (ROOT / p.rstrip("/")).exists() and "*" not in p]
    assert not missing, f"the map names what is not in the tree: {sorted(missing)}"
    unmapped = []
    for module, path in modules().items():
        rel = path.relative_to(ROOT).as_posix()
        if path.name == "__init__.py":
            rel = rel.removesuffix("__init__.py")
        folder = path.parent.relative_to(ROOT).as_posix() + "/"
        stem = path.stem
        covered = rel in named or any(
            (f"`{folder}" in row or row.startswith(f"| `{folder}")) and (f"`{stem}" in row)
            for row in rows
        )
        if path.name == "__init__.py":
            covered = rel in named
        if not covered and module not in FREE:
            unmapped.append(rel)
    assert not unmapped, f"modules the map does not name: {unmapped}"


@pytest.mark.parametrize("pkg", sorted(LAYERS))
def test_each_layer_is_a_package(pkg: str) -> None:
    assert (ROOT / pkg.replace(".", "/") / "__init__.py").is_file()
