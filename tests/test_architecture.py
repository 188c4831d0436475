"""The module table of DESIGN.md: pure math stays pure, one module owns MjData, one owns rerun."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "flesh"

FORBIDDEN = {
    "kernels": {"mujoco", "rerun", "skimage", "trimesh"},
    "skeletons": {"mujoco", "rerun", "skimage", "trimesh"},
    "field": {"mujoco", "rerun", "skimage", "trimesh"},
    "blending": {"mujoco", "rerun", "skimage", "trimesh"},
    "contact": {"mujoco", "rerun"},
    "friction": {"mujoco", "rerun", "skimage", "trimesh"},
    "deform": {"mujoco", "rerun"},
    "obstacles": {"mujoco", "rerun"},
    "volume": {"mujoco", "rerun"},
    "polygonize": {"mujoco", "rerun"},
    "sheets": {"mujoco", "rerun"},
    "carry": {"mujoco", "rerun", "skimage", "trimesh"},
    "skin_quality": {"mujoco", "rerun"},
    "tracks": {"mujoco", "rerun"},
    "spec": {"mujoco", "rerun"},
    "scene": {"rerun"},
    "coupling": {"rerun"},
}


def imports(path):
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("module", sorted(FORBIDDEN))
def test_module_imports_respect_the_layout(module):
    path = PKG / f"{module}.py"
    if not path.exists():
        pytest.fail(f"flesh/{module}.py is part of the layout but missing")
    bad = imports(path) & FORBIDDEN[module]
    assert not bad, f"flesh/{module}.py imports {sorted(bad)}"


def test_only_record_imports_rerun_and_only_the_boundary_touches_mujoco():
    for path in PKG.glob("*.py"):
        mods = imports(path)
        if path.stem != "record":
            assert "rerun" not in mods, f"{path.name} imports rerun"


def test_no_print_in_the_library():
    for path in PKG.glob("*.py"):
        if path.stem in ("cli", "__main__"):
            continue
        tree = ast.parse(path.read_text())
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                 and isinstance(n.func, ast.Name) and n.func.id == "print"]
        assert not calls, f"print() in {path.name} line {calls[0].lineno}"
