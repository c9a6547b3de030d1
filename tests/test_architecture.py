"""The layout of docs/architecture.md: which room may import which."""

import ast
import pathlib

import pytest

PKG = pathlib.Path(__file__).resolve().parents[1] / "src" / "jaxrot"

# room -> layer (docs/architecture.md); rooms planned but not yet present are listed too.
LAYERS = {
    "_numerics": 0,
    "_representations": 1,
    "_analysis": 2,
    "_lie": 2,
    "_fitting": 3,
    "_distributions": 3,
    "_objects": 4,
    "_learning": 5,
    "_manifold": 5,
    "_tools": 5,
}


def _room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "jaxrot" else None


def _imports(path: pathlib.Path):
    """(line, absolute jaxrot module) for every import of a jaxrot module in `path`."""
    rel = path.relative_to(PKG.parent).with_suffix("")
    package = list(rel.parts[:-1])
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] == "jaxrot":
                for alias in node.names:
                    yield node.lineno, f"{mod}.{alias.name}" if mod.count(".") < 1 else mod
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "jaxrot":
                    yield node.lineno, alias.name


MODULES = sorted(p for p in PKG.rglob("*.py") if p.parent != PKG)
# Public submodules (`jaxrot.manifold`): files at the top that re-export one room.
PUBLIC_SUBMODULES = {"manifold.py": "_manifold"}


def test_every_room_is_known():
    rooms = {p.parent.name for p in MODULES}
    assert rooms <= set(LAYERS), rooms - set(LAYERS)
    top = {p.name for p in PKG.glob("*.py")}
    assert top == {"__init__.py", "__main__.py", *PUBLIC_SUBMODULES}, top


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PKG)))
def test_imports_go_down_the_layers(path):
    room = path.parent.name
    for line, mod in _imports(path):
        other = _room(mod)
        if other is None or other == room or mod == "jaxrot.__version__":
            continue
        assert other in LAYERS, f"{path.name}:{line} imports {mod}, which is in no room"
        assert LAYERS[other] < LAYERS[room], (
            f"{path.relative_to(PKG)}:{line} imports {mod}: room {room} (layer "
            f"{LAYERS[room]}) may import only from lower layers, not {other} "
            f"(layer {LAYERS[other]})"
        )


def test_numerics_imports_nothing_of_jaxrot_outside_itself():
    for path in (PKG / "_numerics").glob("*.py"):
        for line, mod in _imports(path):
            assert _room(mod) in (None, "_numerics"), f"{path.name}:{line} imports {mod}"


def test_init_only_reexports():
    tree = ast.parse((PKG / "__init__.py").read_text())
    for node in tree.body:
        ok = isinstance(node, ast.ImportFrom | ast.Expr) or (
            isinstance(node, ast.Assign)
            and all(
                isinstance(t, ast.Name) and t.id in ("__version__", "__all__") for t in node.targets
            )
        )
        assert ok, f"__init__.py line {node.lineno}: only imports, __version__ and __all__"


@pytest.mark.parametrize("name", sorted(PUBLIC_SUBMODULES))
def test_public_submodules_only_reexport_their_room(name):
    """`jaxrot/manifold.py` holds imports from its room and `__all__`, nothing else."""
    path = PKG / name
    tree = ast.parse(path.read_text())
    for node in tree.body:
        ok = isinstance(node, ast.ImportFrom | ast.Expr) or (
            isinstance(node, ast.Assign)
            and all(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets)
        )
        assert ok, f"{name} line {node.lineno}: only imports and __all__"
    rooms = {_room(mod) for _, mod in _imports(path)}
    assert rooms == {PUBLIC_SUBMODULES[name]}, rooms
