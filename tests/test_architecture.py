"""The module table of DESIGN.md: pure math stays pure, one module owns MjData, one owns rerun."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "flesh"

FORBIDDEN = {
    "kernels": {"mujoco", "rerun", "skimage", "trimesh"},
    "skeletons": {"mujoco", "rerun", "skimage", "trimesh"},
    "field": {"mujoco", "rerun", "skimage", "trimesh"},
    "field_batch": {"mujoco", "rerun", "skimage", "trimesh"},
    "blending": {"mujoco", "rerun", "skimage", "trimesh"},
    "contact": {"mujoco", "rerun"},
    "friction": {"mujoco", "rerun", "skimage", "trimesh"},
    "deform": {"mujoco", "rerun"},
    "obstacles": {"mujoco", "rerun"},
    "volume": {"mujoco", "rerun"},
    "polygonize": {"mujoco", "rerun"},
    "marching": {"mujoco", "rerun"},
    "sheets": {"mujoco", "rerun"},
    "carry": {"mujoco", "rerun", "skimage", "trimesh"},
    "relax": {"mujoco", "rerun", "skimage", "trimesh"},
    "skin_quality": {"mujoco", "rerun"},
    "tracks": {"mujoco", "rerun"},
    "spec": {"mujoco", "rerun"},
    "scene": {"rerun"},
    "coupling": {"rerun"},
    "keys": {"mujoco", "rerun", "skimage", "trimesh", "numpy", "flesh"},
    "engine": {"rerun"},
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
        if path.stem != "record_empty":  # the SDK's core, for an empty file without rerun
            assert "rerun_bindings" not in mods, f"{path.name} imports rerun_bindings"


def test_no_print_in_the_library():
    for path in PKG.glob("*.py"):
        if path.stem in ("cli", "__main__"):
            continue
        tree = ast.parse(path.read_text())
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                 and isinstance(n.func, ast.Name) and n.func.id == "print"]
        assert not calls, f"print() in {path.name} line {calls[0].lineno}"


# ------------------------------------------------------------------ MuJoCo writes
MUJOCO_OWNER = "coupling"  # the only module that writes MjData or edits MjModel
MUJOCO_ROOTS = {"data", "model", "d", "m"}  # the names flesh gives MjData / MjModel
READ_ONLY_MJ = {"mj_id2name", "mj_name2id", "mj_versionString"}  # lookups, no state
IN_PLACE_METHODS = {"fill", "put", "itemset", "setfield", "sort", "resize"}
IN_PLACE_FUNCS = {"copyto", "put", "place", "putmask"}  # numpy functions writing argument 0


def _root(node):
    """The MuJoCo object a store or call target writes into: for ``data.qpos[...]``,
    ``m.opt.timestep``, ``self.data.ctrl`` the root ``data`` / ``m`` / ``data``, provided a
    field of it is reached (``d[i]``, a dict, and ``self.model = ...``, a binding, are not);
    else None."""
    fields = 0
    while isinstance(node, ast.Attribute | ast.Subscript):
        if isinstance(node, ast.Attribute):
            if node.attr in ("data", "model") and isinstance(node.value, ast.Name):
                return node.attr if fields else None
            fields += 1
        node = node.value
    if isinstance(node, ast.Name) and fields:
        return node.id
    return None


def _mujoco_writes(source: str) -> list[str]:
    """Line-numbered descriptions of MjData/MjModel writes and MuJoCo calls in a module."""
    tree = ast.parse(source)
    out = []
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, ast.AugAssign | ast.AnnAssign) and node.value is not None:
            targets = [node.target]
        for t in targets:
            for el in (t.elts if isinstance(t, ast.Tuple) else [t]):
                if isinstance(el, ast.Attribute | ast.Subscript) and _root(el) in MUJOCO_ROOTS:
                    out.append(f"line {node.lineno}: store into {ast.unparse(el)}")
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Attribute):
                if (isinstance(f.value, ast.Name) and f.value.id == "mujoco"
                        and f.attr.startswith("mj_") and f.attr not in READ_ONLY_MJ):
                    out.append(f"line {node.lineno}: mujoco.{f.attr}()")
                elif f.attr == "MjData" and isinstance(f.value, ast.Name) \
                        and f.value.id == "mujoco":
                    out.append(f"line {node.lineno}: mujoco.MjData()")
                elif f.attr in IN_PLACE_METHODS and _root(f.value) in MUJOCO_ROOTS \
                        and isinstance(f.value, ast.Attribute | ast.Subscript):
                    out.append(f"line {node.lineno}: in-place {ast.unparse(f)}()")
                elif (f.attr in IN_PLACE_FUNCS and node.args
                      and isinstance(node.args[0], ast.Attribute | ast.Subscript)
                      and _root(node.args[0]) in MUJOCO_ROOTS):
                    out.append(f"line {node.lineno}: {ast.unparse(f)}({ast.unparse(node.args[0])})")
    return out


@pytest.mark.parametrize("snippet", [
    "data.xfrc_applied[3] = 0.0", "self.data.qpos[:] = q", "model.geom_contype[g] = 0",
    "m.opt.timestep = 1e-3", "d.ctrl[a] += 1", "mujoco.mj_step(m, d)",
    "np.copyto(data.qvel, v)", "self.model.qpos_spring.fill(0)", "sim.data.mocap_pos[0] = p",
    "d = mujoco.MjData(m)",
])
def test_the_mujoco_write_check_sees_writes(snippet):
    assert _mujoco_writes(snippet), snippet


@pytest.mark.parametrize("snippet", [
    "x = data.qpos[0]", "t = float(d.time)", "mujoco.mj_id2name(m, 1, 0)", "data = {}",
    "self.model = scene.model", "q = d.xpos.copy()",
])
def test_the_mujoco_write_check_ignores_reads(snippet):
    assert not _mujoco_writes(snippet), snippet


def test_only_coupling_writes_mjdata_or_edits_mjmodel():
    """DESIGN.md: coupling.py is the one module that touches MuJoCo's state; every other
    module reads (ids, poses) and calls coupling for writes and MuJoCo's stages."""
    bad = {}
    for path in sorted(PKG.glob("*.py")):
        if path.stem == MUJOCO_OWNER:
            continue
        found = _mujoco_writes(path.read_text())
        if found:
            bad[path.name] = found
    assert not bad, f"MuJoCo writes outside coupling.py: {bad}"
