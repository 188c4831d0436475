"""Live viewing: ``flesh run --connect`` streams to a Rerun server the test starts itself (the
``rerun`` binary of the rerun-sdk wheel, saving what it receives), beside the ``--out`` file;
``--spawn`` without a display says so in one line and exits 2."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import time

import numpy as np
import pytest
from rerun.chunk import RrdReader

from flesh.cli import main
from flesh.record import read_rrd

FRAMES = 3
FLOOR = "ball/visual_geometries/world/floor"  # a static entity of the ball scene
WAIT = 60.0  # s: the server starts and the stream arrives well within this on a loaded machine


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(ok, what: str) -> None:
    t0 = time.monotonic()
    while not ok():
        if time.monotonic() - t0 > WAIT:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.2)


def _listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _skin_positions(path) -> dict[int, np.ndarray]:
    out = {}
    for chunk in RrdReader(path).stream():
        if chunk.entity_path != "/world/skin/ball" or chunk.is_static:
            continue
        b = chunk.to_record_batch()
        if "Mesh3D:vertex_positions" not in b.schema.names:
            continue
        for fr, v in zip(b.column("frame").to_pylist(),
                         b.column("Mesh3D:vertex_positions").to_pylist(), strict=True):
            if v is not None:
                out[fr] = np.array(v)
    return out


@pytest.mark.skipif(shutil.which("rerun") is None, reason="no rerun binary (rerun-sdk wheel)")
# the server's file is read while the server still writes it, so it has no footer yet
@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_connect_streams_the_skins_to_a_server_beside_the_file(tmp_path, capsys):
    port = _free_port()
    received = tmp_path / "received.rrd"
    log = open(tmp_path / "server.log", "wb")  # noqa: SIM115 - closed in finally
    # a session of its own: ``rerun`` may be a wrapper (a pyenv shim, the wheel's launcher)
    # whose child is the real server, so the whole group is stopped, not the wrapper alone
    server = subprocess.Popen(["rerun", "--port", str(port), "--save", str(received)],
                              stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        _wait(lambda: _listening(port), f"the rerun server on port {port}")
        out = tmp_path / "run.rrd"
        assert main(["run", "ball", "--frames", str(FRAMES), "--connect", f"127.0.0.1:{port}",
                     "--out", str(out), "--no-progress"]) == 0
        assert f"streaming to rerun+http://127.0.0.1:{port}/proxy" in capsys.readouterr().err
        # the server writes what it received in its own order: wait for the static floor
        # too (under load it came after the last skin, and a kill before it lost it)
        _wait(lambda: received.exists() and len(_skin_positions(received)) == FRAMES
              and FLOOR in read_rrd(received), "the skins of every frame and the floor at the "
              "server")
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
        log.close()
    got, want = _skin_positions(received), _skin_positions(out)
    assert sorted(got) == sorted(want) == list(range(FRAMES))
    for k in want:  # the same stream as the file: the same skin at every frame
        assert np.array_equal(got[k], want[k]) and len(got[k]) > 100
    assert FLOOR in read_rrd(received)


def test_spawn_without_a_display_says_so_and_exits_2(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["run", "ball", "--frames", "1", "--spawn", "--out",
                 str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--spawn" in err[0] and "display" in err[0], err
    assert not (tmp_path / "x.rrd").exists()  # nothing simulated, nothing written


def test_no_record_writes_no_file(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "ball", "--frames", "1", "--no-record", "--no-progress"]) == 0
    assert not list(tmp_path.glob("*.rrd"))
    assert "(none: --no-record)" in capsys.readouterr().out
