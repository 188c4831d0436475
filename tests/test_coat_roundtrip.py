"""Authoring round trip: ``flesh coat model.xml -o model.toml`` then ``flesh run model.xml``
(which reads that TOML) is the auto-coat run, to the last bit: the same summary and the same
exported skins, for the bundled dm_control humanoid and a small arm."""

from __future__ import annotations

import filecmp
import json
import shutil
import tomllib
from pathlib import Path

import pytest

from flesh.cli import main

DATA = Path(__file__).parent / "data"
FRAMES = {"dm_humanoid": 14, "arm": 14}  # both first touch the floor at frame 12
VOLATILE = ("wall_time", "real_time_factor", "frames_per_second", "recording")

ARM = """<mujoco model="arm">
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.05"/>
    <body name="shoulder" pos="0 0 0.3">
      <geom name="base" type="sphere" size="0.04" contype="0" conaffinity="0"/>
      <body name="upper" euler="0 80 0">
        <joint name="j0" type="hinge" axis="0 1 0" damping="0.02"/>
        <geom name="upper_geom" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.03"/>
        <body name="fore" pos="0 0 -0.2">
          <joint name="j1" type="hinge" axis="0 1 0" damping="0.02"/>
          <geom name="fore_geom" type="capsule" fromto="0 0 0 0 0 -0.15" size="0.025"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _run(xml: Path, frames: int, tag: str) -> tuple[dict, Path]:
    out = xml.parent / tag
    code = main(["--quiet", "run", str(xml), "--frames", str(frames), "--out",
                 str(out.with_suffix(".rrd")), "--summary", str(out.with_suffix(".json")),
                 "--export", str(out)])
    assert code == 0
    summary = json.loads(out.with_suffix(".json").read_text())
    for k in VOLATILE:
        summary.pop(k)
    return summary, out


@pytest.mark.parametrize("name", sorted(FRAMES))
def test_coat_then_run_is_the_auto_coat_run(tmp_path, capsys, name):
    if name == "arm":
        xml = tmp_path / "arm.xml"
        xml.write_text(ARM)
    else:
        shutil.copytree(DATA, tmp_path / "data")
        xml = tmp_path / "data" / f"{name}.xml"
    auto, auto_dir = _run(xml, FRAMES[name], "auto")
    assert main(["--quiet", "coat", str(xml), "-o", str(xml.with_suffix(".toml"))]) == 0
    assert capsys.readouterr() == ("", ""), "--quiet: nothing on the terminal"
    text = xml.with_suffix(".toml").read_text()
    doc = tomllib.loads(text)
    assert doc["contact"]["pressure"] != 1.0e5, "the model-scaled pressure is written"
    assert "e-1" not in text and "e-2" not in text, "round-off prints as 0"
    coated, coated_dir = _run(xml, FRAMES[name], "coated")
    assert coated == auto
    assert auto["max_penetration"] > 0.0 and auto["warnings"] == 0, "a contact was simulated"
    files = sorted(p.name for p in auto_dir.iterdir())
    assert files and files == sorted(p.name for p in coated_dir.iterdir())
    assert all(filecmp.cmp(auto_dir / f, coated_dir / f, shallow=False) for f in files)
