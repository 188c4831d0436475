"""The public package: what ``import flesh`` gives, ``python -m flesh``, ``--version``,
``--quiet``, the license and typing markers a wheel ships."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import flesh
from flesh.cli import main

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_public_names_resolve():
    for name in flesh.__all__:
        assert getattr(flesh, name) is not None, name
    assert flesh.Recorder.__module__ == "flesh.record"
    assert issubclass(flesh.Simulation, flesh.Engine)
    assert issubclass(flesh.SceneError, flesh.FleshError)


def test_python_dash_m_flesh_prints_the_version():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "flesh", "--version"], capture_output=True,
                       text=True, env=env, timeout=600, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"flesh {flesh.__version__}"


def test_version_is_the_distribution_version():
    # the installed distribution (an editable install of the main tree here) or the
    # source tree's pyproject: both say the same version in a release
    assert flesh.__version__ == PYPROJECT["project"]["version"]


def test_quiet_run_prints_nothing_and_writes_everything(tmp_path, capsys):
    out, summary = tmp_path / "q.rrd", tmp_path / "q.json"
    code = main(["--quiet", "run", "ball", "--frames", "2", "--out", str(out),
                 "--summary", str(summary)])
    cap = capsys.readouterr()
    assert code == 0 and cap.out == "" and cap.err == ""
    assert out.is_file() and json.loads(summary.read_text())["frames"] == 2
    code = main(["run", "ball", "--frames", "1", "--out", str(out), "--quiet"])
    assert code == 0 and capsys.readouterr().out == ""


def test_license_and_typing_marker_ship():
    lic = (ROOT / "LICENSE").read_text()
    assert lic.startswith("MIT License") and "MIT" in PYPROJECT["project"]["license"]["text"]
    assert (ROOT / "flesh" / "py.typed").is_file()
    assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"]["flesh"]
