"""Tests of flesh.record: every entity and frame written is read back from the .rrd file."""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from flesh.errors import SpecError
from flesh.record import STATIC, GeomShape, Recorder, read_rrd, read_rrd_components
from flesh.record_empty import ALLOCATOR_ENV

NFRAMES = 5
DT = 1.0 / 60.0


def _geoms() -> list[GeomShape]:
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    return [
        GeomShape("floor", "plane", (0.0, 0.0, 0.05), (0.8, 0.8, 0.8, 1.0)),
        GeomShape("ball", "sphere", (0.1, 0.0, 0.0), (1.0, 0.0, 0.0, 1.0)),
        GeomShape("arm", "capsule", (0.05, 0.2, 0.0), (0.0, 1.0, 0.0, 1.0)),
        GeomShape("egg", "ellipsoid", (0.1, 0.05, 0.08), (0.0, 0.0, 1.0, 1.0)),
        GeomShape("crate", "box", (0.1, 0.1, 0.1), (1.0, 1.0, 0.0, 1.0)),
        GeomShape("can", "cylinder", (0.05, 0.1, 0.0), (0.0, 1.0, 1.0, 1.0)),
        GeomShape("rock", "mesh", (0.0, 0.0, 0.0), (0.5, 0.5, 0.5, 1.0), box.vertices, box.faces),
    ]


def _write_full(path: Path, rng: np.random.Generator) -> None:
    """A recording with one of everything, NFRAMES frames."""
    geoms = _geoms()
    names = [g.name for g in geoms]
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.2)
    tracked = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    with Recorder(path) as rec:
        assert rec.enabled
        rec.log_geoms_static(geoms)
        rec.log_skin_topology("tracked", tracked.faces)
        for i in range(NFRAMES):
            rec.set_time(i, i * DT)
            pos = rng.normal(size=(len(names), 3))
            quat = rng.normal(size=(len(names), 4))
            quat /= np.linalg.norm(quat, axis=1, keepdims=True)
            rec.log_geom_poses(names, pos, quat)
            # marching-cubes-like output: topology may change each frame
            rec.log_skin(
                "blob", sphere.vertices * (1 + 0.1 * i), sphere.faces, sphere.vertex_normals
            )
            rec.log_skin_positions("tracked", tracked.vertices + i * 0.01, tracked.vertex_normals)
            rec.log_skeletons(rng.normal(size=(3, 3)), np.full(3, 0.05), rng.normal(size=(2, 2, 3)))
            k = 0 if i == 2 else 4  # no contact at frame 2 is normal
            rec.log_contacts(rng.normal(size=(k, 3)), rng.normal(size=(k, 3)), scale=0.01)
            rec.log_scalars({"volume/total": 1.0 + i, "volume/arm": 0.5, "force/max": 2.0 * i})


@pytest.mark.parametrize("seed", [0])
def test_every_entity_and_frame_is_read_back(tmp_path: Path, seed: int) -> None:
    path = tmp_path / "full.rrd"
    _write_full(path, np.random.default_rng(seed))
    frames = read_rrd(path)
    every = set(range(NFRAMES))
    expected = [f"world/geoms/{g.name}" for g in _geoms()] + [
        "world/skin/blob",
        "world/skin/tracked",
        "world/skeletons/points",
        "world/skeletons/segments",
        "world/contacts/points",
        "world/contacts/forces",
        "plots/volume/total",
        "plots/volume/arm",
        "plots/force/max",
    ]
    for entity in expected:
        assert frames.get(entity) == every, (entity, frames.get(entity))
    assert frames["world"] == set()  # static view coordinates only

    comps = read_rrd_components(path)
    assert comps["world"]["ViewCoordinates:xyz"] == {STATIC}
    for g in _geoms():
        geom = comps[f"world/geoms/{g.name}"]
        assert geom["Transform3D:translation"] == every
        assert geom["Transform3D:quaternion"] == every
        assert any(STATIC in v for k, v in geom.items() if not k.startswith("Transform3D"))
    # tracked skin: triangle indices once (first frame), positions every frame
    tracked = comps["world/skin/tracked"]
    assert tracked["Mesh3D:triangle_indices"] == {0}
    assert tracked["Mesh3D:vertex_positions"] == every
    assert tracked["Mesh3D:vertex_normals"] == every
    assert comps["world/skin/blob"]["Mesh3D:triangle_indices"] == every


def test_geom_quaternion_is_converted_to_xyzw(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    path = tmp_path / "quat.rrd"
    wxyz = np.array([[0.5, 0.1, 0.2, 0.3]])
    wxyz /= np.linalg.norm(wxyz)
    with Recorder(path) as rec:
        rec.set_time(0, 0.0)
        rec.log_geom_poses(["g"], [[1.0, 2.0, 3.0]], wxyz)
    (chunk,) = [c for c in RrdReader(path).stream() if c.entity_path == "/world/geoms/g"]
    q = np.asarray(chunk.to_record_batch().column("Transform3D:quaternion").to_pylist()[0][0])
    np.testing.assert_allclose(q, wxyz[0, [1, 2, 3, 0]], rtol=1e-6)


@pytest.mark.parametrize("chunking", ["default", "chunk_per_frame"])
def test_topology_once_is_smaller_than_full_meshes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, chunking: str
) -> None:
    """Sizes depend on Rerun's batcher: by default (a chunk every 200 ms or 2 MiB) the frames
    of this fast loop share chunks and LZ4 compresses the repeated triangle indices away; with
    one chunk per frame (a slow simulation) the indices are paid for every frame."""
    if chunking == "chunk_per_frame":
        monkeypatch.setenv("RERUN_FLUSH_NUM_ROWS", "1")
    rng = np.random.default_rng(0)
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.1)  # 2562 vertices, 5120 faces
    nframes = 30
    frames = []
    for i in range(nframes):
        v = mesh.vertices * (1 + 0.01 * i) + rng.normal(scale=1e-3, size=mesh.vertices.shape)
        n = v / np.linalg.norm(v, axis=1, keepdims=True)
        frames.append((v, n))
    full, tracked = tmp_path / "full.rrd", tmp_path / "tracked.rrd"
    with Recorder(full) as rec:
        for i, (v, n) in enumerate(frames):
            rec.set_time(i, i * DT)
            rec.log_skin("s", v, mesh.faces, n)
    with Recorder(tracked) as rec:
        rec.log_skin_topology("s", mesh.faces)
        for i, (v, n) in enumerate(frames):
            rec.set_time(i, i * DT)
            rec.log_skin_positions("s", v, n)
    size_full, size_tracked = full.stat().st_size, tracked.stat().st_size
    print(
        f"[{chunking}] {nframes} frames, {len(mesh.vertices)} vertices, {len(mesh.faces)} faces: "
        f"full mesh each frame {size_full} B, topology once {size_tracked} B "
        f"({size_full / size_tracked:.2f}x)"
    )
    every = set(range(nframes))
    assert read_rrd(full)["world/skin/s"] == read_rrd(tracked)["world/skin/s"] == every
    assert size_tracked < size_full


def test_empty_meshes_and_contacts_do_not_crash(tmp_path: Path) -> None:
    path = tmp_path / "empty.rrd"
    mesh = trimesh.creation.icosphere(subdivisions=1)
    with Recorder(path) as rec:
        rec.log_skin_topology("t", mesh.faces)
        for i in range(4):
            rec.set_time(i, i * DT)
            empty = i in (1, 2)
            if empty:
                rec.log_skin("mc", np.zeros((0, 3)), [])
            else:
                rec.log_skin("mc", mesh.vertices, mesh.faces)
            rec.log_skin_positions("t", np.zeros((0, 3)) if empty else mesh.vertices)
            rec.log_contacts(np.zeros((0, 3)), np.zeros((0, 3)))
            rec.log_skeletons(np.zeros((0, 3)), np.zeros(0), np.zeros((0, 2, 3)))
    comps = read_rrd_components(path)
    assert comps["world/skin/mc"]["Mesh3D:vertex_positions"] == {0, 1, 2, 3}
    # the tracked topology is cleared by the empty frames and resent after them
    assert comps["world/skin/t"]["Mesh3D:triangle_indices"] == {0, 1, 3}
    assert read_rrd(path)["world/contacts/forces"] == {0, 1, 2, 3}


def test_recording_closed_after_an_exception_keeps_frames(tmp_path: Path) -> None:
    path = tmp_path / "crash.rrd"
    with pytest.raises(RuntimeError, match="diverged"):
        with Recorder(path) as rec:
            for i in range(NFRAMES):
                if i == 3:
                    raise RuntimeError("simulation diverged")
                rec.set_time(i, i * DT)
                rec.log_scalars({"energy/kinetic": float(i)})
    assert not rec.enabled
    rec.close()  # closing twice is harmless
    assert read_rrd(path)["plots/energy/kinetic"] == {0, 1, 2}


def test_buffered_scalars_are_written_when_sending_the_transforms_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``close`` sends the plots' scalars it buffered (TF_BUFFER_FRAMES frames) even when
    sending the buffered transforms raises first (an interrupt, Rerun refusing the chunk):
    the error still reaches the caller, and the file keeps every frame's scalars."""
    path = tmp_path / "tf_failed.rrd"
    rec = Recorder(path)
    for i in range(NFRAMES):
        rec.set_time(i, i * DT)
        rec.log_scalars({"energy/kinetic": float(i)})

    def refuse() -> None:
        raise RuntimeError("transforms refused")

    monkeypatch.setattr(rec, "_send_transforms", refuse)
    with pytest.raises(RuntimeError, match="refused"):
        rec.close()
    assert not rec.enabled
    assert read_rrd(path)["plots/energy/kinetic"] == set(range(NFRAMES))


def test_killed_writer_leaves_readable_prefix(tmp_path: Path) -> None:
    """A process that dies without close() still leaves the flushed frames readable
    (``Recorder.flush`` sends the scalars and transforms it buffers, TF_BUFFER_FRAMES)."""
    path = tmp_path / "killed.rrd"
    code = (
        "import os\n"
        "from flesh.record import Recorder\n"
        f"rec = Recorder({str(path)!r})\n"
        "for i in range(3):\n"
        "    rec.set_time(i, i / 60)\n"
        "    rec.log_scalars({'energy/kinetic': float(i)})\n"
        "rec.flush()\n"
        "os._exit(1)\n"
    )
    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-c", code], cwd=root, check=False, timeout=60)
    with pytest.warns(Warning, match="footer"):  # Rerun notes the file is truncated
        frames = read_rrd(path)
    assert frames["plots/energy/kinetic"] == {0, 1, 2}


def test_rerun_off_warns_and_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    monkeypatch.setenv("RERUN", "off")
    path = tmp_path / "off.rrd"
    with caplog.at_level(logging.WARNING, logger="flesh.record"):
        with Recorder(path) as rec:
            rec.set_time(0, 0.0)
            rec.log_scalars({"force/max": 1.0})
    assert not rec.enabled
    assert "RERUN=off" in caplog.text
    assert not path.exists()


def test_disabled_recorder_is_a_no_op(tmp_path: Path) -> None:
    path = tmp_path / "none.rrd"
    with Recorder(path, enabled=False) as rec:
        rec.set_time(0, 0.0)
        rec.log_skin("s", np.zeros((3, 3)), [[0, 1, 2]])
    assert not path.exists()


def test_bad_inputs_raise_spec_error(tmp_path: Path) -> None:
    with Recorder(tmp_path / "bad.rrd") as rec:
        with pytest.raises(SpecError, match="type"):
            rec.log_geoms_static([GeomShape("x", "hfield", (1, 1, 1))])
        with pytest.raises(SpecError, match="quat"):
            rec.log_geom_poses(["a"], np.zeros((1, 3)), np.zeros((1, 3)))
        with pytest.raises(SpecError, match="log_skin_topology"):
            rec.log_skin_positions("nope", np.zeros((3, 3)))
        with pytest.raises(SpecError, match="faces"):
            rec.log_skin("s", np.zeros((3, 3)), [[0, 1, 3]])
        with pytest.raises(SpecError, match="contact forces"):
            rec.log_contacts(np.zeros((2, 3)), np.zeros((3, 3)))


TWO_BODIES = """<mujoco><worldbody>
  <body name="a"><freejoint/><geom type="sphere" size="0.1"/>
    <body name="b" pos="0 0 0.3"><joint type="hinge"/><geom type="sphere" size="0.05"/></body>
  </body></worldbody></mujoco>"""


def _chunk_counts(path: Path) -> dict[str, int]:
    from collections import Counter

    from rerun.chunk import RrdReader

    return Counter(c.entity_path.lstrip("/") for c in RrdReader(path).stream()
                   if not c.is_static)


@pytest.mark.parametrize("env_rows", [None, "1"])
def test_a_file_alone_gets_few_big_chunks_and_every_frame(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, env_rows: str | None
) -> None:
    """The file sink keeps an index entry of every chunk in memory until the footer: a file
    alone batches an entity's rows into few chunks (the moving links' transforms, the
    skeletons, contacts, wrenches and the plots' scalars too, which ``send_columns`` sent as a
    chunk a frame, or a ``log`` a series and frame); Rerun's own environment variable still
    wins for what the batcher chunks. Every frame's transforms read back as logged."""
    import mujoco

    from flesh import bodytree
    from flesh.record import FILE_FLUSH_ROWS, TF_BUFFER_FRAMES, read_rrd_transforms

    if env_rows is not None:
        monkeypatch.setenv("RERUN_FLUSH_NUM_ROWS", env_rows)
    model = mujoco.MjModel.from_xml_string(TWO_BODIES)
    tree = bodytree.body_tree(model, "two")
    rng = np.random.default_rng(3)
    n = TF_BUFFER_FRAMES + 50  # a full buffer and a partial one sent at close
    poses = []
    path = tmp_path / "few.rrd"
    with Recorder(path) as rec:
        for i in range(n):
            rec.set_time(i, i * DT)
            p = rng.normal(size=(model.nbody, 3))
            q = rng.normal(size=(model.nbody, 4))
            q /= np.linalg.norm(q, axis=1, keepdims=True)
            poses.append((p, q))
            rec.log_body_poses(tree, p, q)
            rec.log_scalars({"energy/kinetic": float(i)})
            rec.log_skeletons(p[:1], np.ones(1), np.zeros((0, 2, 3)))  # buffered likewise
            rec.log_wrenches(p[:1], np.ones((1, 6)), 1.0, 1.0)  # buffered likewise
            rec.log_skin("probe", p[:3], np.array([[0, 1, 2]]))  # through the batcher
    counts = _chunk_counts(path)
    assert counts["two/tf"] == 2  # one per TF_BUFFER_FRAMES frames (send_columns, no batcher)
    # the scalars likewise (send_columns per series, buffered as the transforms are)
    assert counts["plots/energy/kinetic"] == 2
    rows = FILE_FLUSH_ROWS if env_rows is None else int(env_rows)
    assert counts["world/skin/probe"] == -(-n // rows)  # ceil: no tick in this loop
    # skeletons, contacts and wrenches are buffered as the transforms are
    assert counts["world/skeletons/points"] == counts["world/skeletons/segments"] == 2
    assert counts["world/xfrc"] == 2
    # ... each value at its frame and simulated time, as logged
    from rerun.chunk import RrdReader

    got = {}
    for c in RrdReader(path).stream():
        b = c.to_record_batch()
        if c.entity_path.lstrip("/") == "plots/energy/kinetic" and "Scalars:scalars" in \
                b.schema.names:
            ns = b.column("sim_time").cast("int64").to_pylist()
            for fr, t, v in zip(b.column("frame").to_pylist(), ns,
                                b.column("Scalars:scalars").to_pylist(), strict=True):
                got[fr] = (t, v)
    assert sorted(got) == list(range(n))
    for i in (0, TF_BUFFER_FRAMES - 1, TF_BUFFER_FRAMES, n - 1):
        t, v = got[i]
        assert v == [float(i)] and abs(t * 1e-9 - i * DT) < 1e-6  # sim_time in ns
    moving = [k for k in tree.links if k.moving]
    tfs = read_rrd_transforms(path)
    for link in moving:
        got = tfs[link.child][1]
        assert sorted(got) == list(range(n))
        for i in (0, TF_BUFFER_FRAMES - 1, TF_BUFFER_FRAMES, n - 1):
            p, q = poses[i]
            np.testing.assert_allclose(got[i][:3], p[link.body], rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(np.abs(got[i][3:] @ q[link.body]), 1.0, atol=1e-6)


def test_empty_recording_verifies_without_importing_rerun(tmp_path: Path) -> None:
    """What ``flesh run`` leaves when a signal stops it while loading: written by the SDK's
    core alone (the rerun package is not imported), complete (footer), with no data."""
    path = tmp_path / "empty.rrd"
    code = ("import sys\nfrom flesh.record_empty import write_empty_recording\n"
            f"write_empty_recording({str(path)!r})\n"
            "print(sorted(m for m in sys.modules if m == 'rerun' or m.startswith('rerun.')))\n")
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True,
                         text=True, timeout=120, check=True)
    assert res.stdout.strip() == "[]", res.stdout
    verify = subprocess.run(["rerun", "rrd", "verify", str(path)], capture_output=True,
                            text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    assert read_rrd(path) == {"__properties": set()}


@pytest.mark.parametrize("user_value", [None, "25"])
def test_rerun_allocator_purges_freed_memory(user_value: str | None) -> None:
    """mimalloc (the allocator of Rerun's core and of pyarrow) reports the purge delay flesh
    puts in the environment before Rerun loads: 0, so that the chunks Rerun's threads free go
    back to the OS (with mimalloc's default, 1000 ms, a long recording's RSS grew by about
    1.8 kB per frame); a value the user set wins."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MIMALLOC_")}
    env["MIMALLOC_VERBOSE"] = "1"  # mimalloc prints its options when it starts
    if user_value is not None:
        env["MIMALLOC_PURGE_DELAY"] = user_value
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([sys.executable, "-c", "import flesh.record"], cwd=root, env=env,
                         capture_output=True, text=True, timeout=120, check=True)
    delays = re.findall(r"option 'purge_delay': (-?\d+)", res.stderr)
    assert delays, res.stderr[-2000:]  # Rerun's core (and pyarrow's, here) print theirs
    assert set(delays) == {ALLOCATOR_ENV["MIMALLOC_PURGE_DELAY"] if user_value is None
                           else user_value}


@pytest.mark.parametrize("flush_bytes", [None, 64])
def test_buffered_skeletons_and_contacts_read_back_as_logged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, flush_bytes: int | None
) -> None:
    """Skeletons, contacts and wrenches are buffered and sent as columns (a row per frame, each that
    frame's batch): every frame reads back as logged, empty batches included, also when
    the buffer is sent by its size, and when the caller reuses a float32 array it gave; a
    batch logged before any frame is kept too."""
    from rerun.chunk import RrdReader

    from flesh import record

    if flush_bytes is not None:
        monkeypatch.setattr(record, "FILE_FLUSH_BYTES", flush_bytes)
    rng = np.random.default_rng(4)
    path = tmp_path / "batches.rrd"
    logged: dict[str, dict[int, dict[str, np.ndarray]]] = {}
    with Recorder(path) as rec:
        rec.log_skeletons(np.ones((2, 3)), np.ones(2), np.zeros((1, 2, 3)))  # no frame yet
        for i in range(40):
            rec.set_time(i, i * DT)
            p, r = rng.normal(size=(3, 3)), rng.uniform(0.01, 0.1, 3)
            s = rng.normal(size=(i % 3, 2, 3))
            rec.log_skeletons(p, r, s)
            k = 0 if i % 4 == 0 else int(rng.integers(1, 6))
            cp, cf = rng.normal(size=(k, 3)), rng.normal(size=(k, 3))
            given = cp.astype(np.float32)  # float32: logged without a conversion
            rec.log_contacts(given, cf, scale=0.5)
            given[:] = 99.0  # a caller's buffer reused for the next frame
            com = rng.normal(size=(2, 3))
            w = np.zeros((2, 6)) if 5 <= i <= 7 else rng.normal(size=(2, 6))
            rec.log_wrenches(com, w, 0.1, 0.2)
            if not 6 <= i <= 7:  # all-zero wrenches after all-zero ones are not logged
                logged.setdefault("world/xfrc", {})[i] = {
                    "Arrows3D:origins": np.concatenate([com, com]),
                    "Arrows3D:vectors": np.concatenate([w[:, :3] * 0.1, w[:, 3:] * 0.2])}
            logged.setdefault("world/skeletons/points", {})[i] = {
                "Points3D:positions": p, "Points3D:radii": r}
            logged.setdefault("world/skeletons/segments", {})[i] = {"LineStrips3D:strips": s}
            logged.setdefault("world/contacts/points", {})[i] = {"Points3D:positions": cp}
            logged.setdefault("world/contacts/forces", {})[i] = {
                "Arrows3D:origins": cp, "Arrows3D:vectors": cf * 0.5}
    got: dict[str, dict[int, dict]] = {}
    untimed = 0
    for c in RrdReader(path).stream():
        entity = c.entity_path.lstrip("/")
        if entity not in logged or c.is_static:
            continue
        b = c.to_record_batch()
        if "frame" not in b.schema.names:
            untimed += 1
            continue
        for j, fr in enumerate(b.column("frame").to_pylist()):
            got.setdefault(entity, {})[fr] = {n: b.column(n)[j].as_py() for n in b.schema.names
                                              if ":" in n}
    assert untimed >= 2  # the skeletons' points and segments before any frame
    for entity, frames in logged.items():
        assert sorted(got[entity]) == sorted(frames)
        for fr, fields in frames.items():
            for name, value in fields.items():
                back = np.array(got[entity][fr][name], dtype=np.float64).reshape(value.shape)
                np.testing.assert_array_equal(back, value.astype(np.float32))
