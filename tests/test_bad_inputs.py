"""A corpus of bad inputs, each through the command in-process (``flesh.cli.main``): exit 2
(bad input, nothing simulated) or 3 (a failure after the run started), exactly one line on
stderr naming the file and key or the flag and what was received, never a traceback."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from flesh.cli import main

MODELS = Path(__file__).resolve().parents[1] / "models"
BALL_XML = (MODELS / "ball.xml").read_text()
BALL_TOML = (MODELS / "ball.toml").read_text()
MOCAP_XML = BALL_XML.replace(
    "</worldbody>", '  <body name="target" mocap="true" pos="0.5 0 1"/>\n  </worldbody>')
LATIN1 = "# caf\xe9\n".encode("latin-1")  # not UTF-8


def set_key(section: str, line: str, toml: str = BALL_TOML) -> str:
    """``toml`` with ``key = value`` set in ``[section]`` (replaced or added)."""
    key = line.split("=")[0].strip()
    head = f"[{section}]\n"
    if head not in toml:
        return toml + f"\n{head}{line}\n"
    start = toml.index(head) + len(head)
    nxt = re.search(r"^\[", toml[start:], re.M)
    end = start + nxt.start() if nxt else len(toml)
    body = toml[start:end]
    pat = re.compile(rf"^{re.escape(key)}\s*=.*$", re.M)
    body = pat.sub(line, body) if pat.search(body) else line + "\n" + body
    return toml[:start] + body + toml[end:]


def fp(**kw) -> str:
    """A [[flesh_point]] table on the ball (valid unless a keyword overrides)."""
    d = dict(name='"jiggle"', parent='"ball"', mass="0.05", frequency="3.0",
             damping_ratio="0.2", thickness="0.03")
    d.update(kw)
    return BALL_TOML + "\n[[flesh_point]]\n" + "".join(
        f"{k} = {v}\n" for k, v in d.items() if v is not None)


CASES: dict[str, dict] = {}


def case(name, argv, words, code=2, files=None, toml=None, xml=None):
    assert name not in CASES, name
    CASES[name] = dict(argv=argv, words=words, code=code, files=files or {}, toml=toml,
                       xml=xml)


RUN = ["run", "b.xml", "--frames", "2", "--out", "x.rrd", "--no-progress"]

# -- command-line flags (argparse's own errors are one line too) -------------------------
for flag, bad, word in [
        ("--frames", "-3", "--frames"), ("--frames", "0", "--frames"),
        ("--frames", "abc", "--frames"), ("--frames", "1.5", "--frames"),
        ("--frames", "1e3", "--frames"), ("--frames", "99999999999", "99999999999"),
        ("--duration", "-1", "--duration"), ("--duration", "0", "--duration"),
        ("--duration", "nan", "nan"), ("--duration", "inf", "inf"),
        ("--duration", "1e308", "1e+308"), ("--duration", "abc", "--duration"),
        ("--duration", "1e6", "--duration"), ("--fps", "0", "--fps"), ("--fps", "-1", "--fps"),
        ("--fps", "nan", "nan"), ("--fps", "inf", "inf"), ("--fps", "abc", "--fps"),
        ("--fps", "1e6", "1e+06"), ("--fps", "1e-4", "0.0001"), ("--fps", "0.5", "0.5"),
        ("--format", "stl", "--format"), ("--skin", "voxels", "--skin")]:
    case(f"flag {flag} {bad}", ["run", "b.xml", flag, bad, "--out", "x.rrd"], [word])
case("fps above the physics rate", RUN + ["--fps", "1000"], ["--fps", "500", "1000", "b.xml"])
case("frames and duration together", RUN + ["--duration", "1"], ["--duration", "--frames"])
case("unknown flag", RUN + ["--bogus"], ["--bogus"])
case("no command", [], ["command"])
case("unknown command", ["fly"], ["fly"])
case("coat without a model", ["coat"], ["model"])
case("--out not rrd", ["run", "b.xml", "--out", "x.txt"], ["--out", "x.txt"])
case("--out into a missing folder", ["run", "b.xml", "--out", "nowhere/x.rrd"],
     ["--out", "nowhere"])
case("--out onto a directory", ["run", "b.xml", "--out", "d.rrd"], ["--out", "d.rrd",
                                                                    "directory"],
     files={"d.rrd/": None})
case("--export onto a file", RUN + ["--export", "e.txt"], ["--export", "e.txt", "file"],
     files={"e.txt": "x"})
case("--export under a file", RUN + ["--export", "e.txt/sub"], ["--export", "e.txt/sub"],
     files={"e.txt": "x"})
case("--summary into a missing folder", RUN + ["--summary", "nowhere/s.json"],
     ["--summary", "nowhere"])
case("--summary onto a directory", RUN + ["--summary", "sd"], ["--summary", "sd", "directory"],
     files={"sd/": None})
case("coat -o into a missing folder", ["coat", "b.xml", "-o", "nowhere/c.toml"],
     ["-o", "nowhere"])
case("coat -o onto a directory", ["coat", "b.xml", "-o", "cd"], ["-o", "cd"], files={"cd/": None})
case("coat of a missing model", ["coat", "nope.xml"], ["nope.xml"])
case("--track missing", RUN + ["--track", "none.csv"], ["--track", "none.csv"])
case("--track directory", RUN + ["--track", "tdir"], ["--track", "tdir"], files={"tdir/": None})

# -- scene files ------------------------------------------------------------------------
case("missing MJCF", ["run", "nowhere.xml"], ["nowhere.xml"])
case("unknown bundled scene", ["run", "baal"], ["baal", "ball"])
case("scene is a directory", ["run", "sc.xml"], ["sc.xml", "directory"], files={"sc.xml/": None})
case("malformed MJCF", RUN, ["b.xml"], xml=BALL_XML.replace("</worldbody>", ""))
case("empty MJCF", RUN, ["b.xml"], xml="")
case("MJCF not mujoco", RUN, ["b.toml", "skeletons"], xml="<robot/>")
case("MJCF not UTF-8", RUN, ["b.xml", "UTF-8"], xml=BALL_XML.encode() + LATIN1,
     toml=fp())
case("TOML not UTF-8", RUN, ["b.toml", "UTF-8", "0xe9"], toml=BALL_TOML.encode() + LATIN1)
case("TOML syntax error", RUN, ["b.toml", "line"], toml=BALL_TOML + "\n[contact\n")
case("TOML duplicate key", RUN, ["b.toml"], toml=BALL_TOML + "\n[render]\nfps = 30.0\n")
case("TOML is a directory", RUN, ["b.toml", "directory"], toml="DIR")
case("TOML is a broken link", RUN, ["b.toml", "broken"], toml="LINK")
case("unknown top-level table", RUN, ["b.toml", "physics"], toml=BALL_TOML + "\n[physics]\n")

# -- TOML keys: type, range, size, names --------------------------------------------------
for section, line, words in [
        ("layer", "isovalue = \"half\"", ["isovalue", "half"]),
        ("layer", "isovalue = -1.0", ["isovalue", "-1"]),
        ("layer", "kernel = \"gauss\"", ["kernel", "gauss"]),
        ("layer", "influence = 0.5", ["influence", "0.5"]),
        ("layer", "influence = nan", ["influence", "nan"]),
        ("layer", "stiffness = -1.0", ["stiffness", "-1"]),
        ("layer", "site_prefix = 3", ["site_prefix", "3"]),
        ("layer", "site_group = -5", ["site_group", "-5"]),
        ("layer", "thicknes = 1.0", ["thicknes"]),
        ("contact", "pressure = \"hard\"", ["pressure", "hard"]),
        ("contact", "pressure = -1.0", ["pressure", "-1"]),
        ("contact", "pressure = 0.0", ["pressure", "0"]),
        ("contact", "pressure = inf", ["pressure", "inf"]),
        ("contact", "pressure = 1e12", ["pressure", "stability limit", "1e+12"]),
        ("contact", "damping = 1e12", ["damping", "stability limit", "1e+12"]),
        ("contact", "damping = -3.0", ["damping", "-3"]),
        ("contact", "c1 = 2.0", ["c1", "2"]),
        ("contact", "bulge_height = -1.0", ["bulge_height", "-1"]),
        ("contact", "bulge_peak = 1.5", ["bulge_peak", "1.5"]),
        ("contact", "anisotropy = \"yes\"", ["anisotropy", "yes"]),
        ("contact", "obstacles = 3", ["obstacles", "3"]),
        ("contact", "obstacles = [\"flor\"]", ["flor", "floor"]),
        ("contact", "obstacles = \"some\"", ["obstacles", "some"]),
        ("contact", "resolution = 100000", ["resolution", "100000"]),
        ("contact", "resolution = 2", ["resolution", "2"]),
        ("contact", "resolution = 1.5", ["resolution", "1.5"]),
        ("contact", "coarse = 100000", ["coarse", "100000"]),
        ("contact", "coarse = true", ["coarse", "true"]),
        ("contact", "presure = 1.0", ["presure", "pressure"]),
        ("render", "fps = 0.0", ["fps", "0"]),
        ("render", "fps = 1e6", ["fps", "1000000"]),
        ("render", "fps = 0.5", ["fps", "0.5"]),
        ("render", "fps = 1000.0", ["fps", "1000"]),
        ("render", "fps = true", ["fps", "true"]),
        ("render", "skin = \"voxels\"", ["skin", "voxels"]),
        ("render", "resolution = 100000", ["resolution", "100000"]),
        ("render", "resolution = 1e20", ["resolution", "1e+20"]),
        ("render", "resolution = 4", ["resolution", "4"]),
        ("render", "resolution = \"64\"", ["resolution", "64"]),
        ("simulation", "duration = -1.0", ["duration", "-1"]),
        ("simulation", "duration = 1e308", ["duration", "1e+308"]),
        ("simulation", "duration = \"long\"", ["duration", "long"]),
        ("simulation", "steps = 3", ["steps"]),
        ("volume", "enabled = \"yes\"", ["enabled", "yes"]),
        ("volume", "alpha = -1.0", ["alpha", "-1"]),
        ("volume", "beta = nan", ["beta", "nan"]),
        ("volume", "rays = 100000", ["rays", "100000"]),
        ("volume", "rays = 2", ["rays", "2"]),
        ("volume", "rate = \"sometimes\"", ["rate", "sometimes"]),
        ("tracks", "files = [\"none.csv\"]", ["none.csv"]),
        ("tracks", "files = \"keys.csv\"", ["files", "keys.csv"]),
        ("tracks", "motion = \"none.npy\"\nfps = 30.0", ["none.npy"]),
        ("tracks", "fps = -1.0", ["fps", "-1"]),
        ("tracks", "interp = \"cubic\"", ["interp", "cubic"]),
        ("tracks", "ends = \"bounce\"", ["ends", "bounce"]),
        ("tracks", "kinematic = true", ["kinematic", "motion"]),
        ("visemes", "file = \"none.json\"", ["none.json"]),
        ("visemes", "control_points = [\"bal\"]", ["control_points", "bal", "ball"]),
        ("visemes", "control_points = [\"ball\"]", ["control_points", "ball", "mocap"]),
        ("groups", "torso = [\"nobody\"]", ["groups", "nobody"]),
        ("groups", "torso = 3", ["torso", "3"]),
        ("blend", "pairs = [[\"ball\", \"bal\"]]", ["blend", "bal"]),
        ("blend", "pairs = [\"ball\"]", ["pairs", "ball"]),
        ("exclude", "pairs = [[\"ball\", \"nobody\"]]", ["exclude", "nobody"]),
        ("substance", "groups = [\"dough\"]", ["substance", "dough"]),
        ("substance", "stiffness = -1.0", ["stiffness", "-1"]),
        ("substance", "rest = 0.1\ncutoff = 0.05", ["cutoff", "0.05"])]:
    case(f"[{section}] {line.splitlines()[0]}", RUN, ["b.toml", *words],
         toml=set_key(section, line))
case("[visemes] unknown viseme shape", RUN, ["b.toml", "QQ"], toml=set_key(
    "visemes", "control_points = [\"ball\"]") + "\n[visemes.shapes]\nQQ = [[0, 0, 0]]\n")
case("[visemes] shapes without control points", RUN, ["b.toml", "control_points"],
     toml=BALL_TOML + "\n[visemes.shapes]\nPP = [[0, 0, 0]]\n")
case("[volume.target] unknown skeleton", RUN, ["b.toml", "skeleton", "flesh_bal"],
     toml=BALL_TOML + '\n[[volume.target]]\nskeleton = "flesh_bal"\ntrack = "x"\n')
case("[volume.target] unknown track", RUN, ["b.toml", "track", "flex"],
     toml=BALL_TOML + '\n[[volume.target]]\nskeleton = "flesh_ball"\ntrack = "flex"\n')
for key, line, words in [
        ("kind", 'kind = "blob"', ["kind", "blob"]),
        ("body", 'body = "bal"', ["body", "bal", "ball"]),
        ("points shape", 'points = [[0, 0]]', ["points"]),
        ("radius", 'radius = -1.0', ["radius", "-1"]),
        ("radii count", 'radii = [0.01, 0.02, 0.03]', ["radii"]),
        ("no name", None, ["name"]),
        ("unknown key", 'colour = "red"', ["colour"])]:
    d = {"name": '"extra"', "kind": '"segment"', "body": '"ball"',
         "points": "[[0, 0, 0], [0.05, 0, 0]]", "radius": "0.02"}
    if line is None:
        d.pop("name")
    else:
        d[line.split("=")[0].strip()] = line.split("=", 1)[1].strip()
    text = BALL_TOML + "\n[[skeleton]]\n" + "".join(f"{k} = {v}\n" for k, v in d.items())
    case(f"[[skeleton]] {key}", RUN, ["b.toml", "skeleton", *words], toml=text)
case("[[skeleton]] duplicate name", RUN, ["b.toml", "flesh_ball"], toml=BALL_TOML + (
    '\n[[skeleton]]\nname = "flesh_ball"\nkind = "point"\nbody = "ball"\n'
    'points = [[0, 0, 0]]\nradius = 0.05\n'))
for key, val, words in [
        ("parent", '"bal"', ["parent", "bal", "ball"]), ("mass", "-0.1", ["mass", "-0.1"]),
        ("mass", None, ["mass"]), ("frequency", "0.0", ["frequency", "0"]),
        ("damping_ratio", '"low"', ["damping_ratio", "low"]),
        ("pos", "[0, 0]", ["pos"]), ("gravcomp", "2.0", ["gravcomp", "2"]),
        ("thickness", "-0.1", ["thickness", "-0.1"]),
        ("group", '"bal"', ["group", "bal", "ball"]), ("group", '""', ["group"]),
        ("name", '"ball"', ["ball"])]:
    case(f"[[flesh_point]] {key} = {val}", RUN, ["b.toml", "flesh_point", *words],
         toml=fp(**{key: val}))

# -- track files ------------------------------------------------------------------------
CSV_HEAD = "time,channel,value\n"
for name, text, words in [
        ("header", "t,c,v\n0,ctrl/a,1\n", ["header"]),
        ("columns", CSV_HEAD + "0,ctrl/a\n", ["3 columns"]),
        ("not a number", CSV_HEAD + "0,free,abc\n", ["abc"]),
        ("nan value", CSV_HEAD + "0,free,nan\n", ["finite", "nan"]),
        ("inf time", CSV_HEAD + "inf,free,1\n", ["finite", "inf"]),
        ("times decrease", CSV_HEAD + "0,free,1\n0.5,free,2\n0.4,free,3\n", ["increasing"]),
        ("equal times", CSV_HEAD + "0,free,1\n0,free,2\n", ["increasing"]),
        ("empty channel", CSV_HEAD + "0,,1\n", ["channel"]),
        ("empty file", "", ["header"]),
        ("unknown actuator", CSV_HEAD + "0,ctrl/nope,1\n1,ctrl/nope,2\n", ["nope"]),
        ("unknown joint", CSV_HEAD + "0,qpos/hinge,1\n1,qpos/hinge,2\n", ["hinge"]),
        ("free joint channel", CSV_HEAD + "0,qpos/ball_free,1\n1,qpos/ball_free,2\n",
         ["ball_free", "hinge or slide"]),
        ("unknown body", CSV_HEAD + "0,mocap/nobody/x,1\n", ["nobody"]),
        ("non-mocap body", CSV_HEAD + "0,mocap/ball/x,1\n", ["ball", "mocap"]),
        ("misspelled ctrl head", CSV_HEAD + "0,ctlr/a,1\n", ["ctlr", "ctrl/"]),
        ("misspelled qpos head", CSV_HEAD + "0,qpso/a,1\n", ["qpso", "qpos/"]),
        ("misspelled mocap head", CSV_HEAD + "0,mocp/a/x,1\n", ["mocp", "mocap/"]),
        ("head without name", CSV_HEAD + "0,ctrl/,1\n", ["ctrl/"]),
        ("not UTF-8", (CSV_HEAD + "0,free,1\n").encode() + LATIN1, ["UTF-8"])]:
    case(f"CSV {name}", RUN + ["--track", "t.csv"], ["t.csv", *words], files={"t.csv": text})
case("track suffix", RUN + ["--track", "t.txt"], ["t.txt", "suffix"], files={"t.txt": "x"})
for name, doc, words in [
        ("invalid", "{", ["invalid JSON"]), ("array", "[]", ["channels"]),
        ("channels not object", {"channels": [1]}, ["channels"]),
        ("channel not object", {"channels": {"a": 3}}, ["channels.a"]),
        ("missing times", {"channels": {"a": {"values": [1]}}}, ["channels.a.times"]),
        ("bool values", {"channels": {"a": {"times": [0, 1], "values": [True, False]}}},
         ["channels.a.values"]),
        ("string times", {"channels": {"a": {"times": ["0"], "values": [1]}}},
         ["channels.a.times"]),
        ("unknown field", {"channels": {"a": {"times": [0], "values": [1], "lerp": 1}}},
         ["lerp"]),
        ("lengths differ", {"channels": {"a": {"times": [0, 1], "values": [1]}}},
         ["channels.a"]),
        ("times decrease", {"channels": {"a": {"times": [1, 0], "values": [1, 2]}}},
         ["channels.a", "increasing"]),
        ("ragged values", {"channels": {"a": {"times": [0, 1], "values": [[1, 2], [3]]}}},
         ["channels.a"]),
        ("bad interp", {"channels": {"a": {"times": [0], "values": [1], "interp": "cubic"}}},
         ["cubic"]),
        ("nan value", '{"channels": {"a": {"times": [0, 1], "values": [NaN, 1]}}}',
         ["channels.a"]),
        ("not UTF-8", b'{"channels": {}}' + LATIN1, ["UTF-8"])]:
    text = doc if isinstance(doc, str | bytes) else json.dumps(doc)
    case(f"JSON {name}", RUN + ["--track", "t.json"], ["t.json", *words],
         files={"t.json": text})
VIS = {"keys": [{"time": 0.0, "viseme": "PP", "weight": 1.0}]}
for name, doc, words in [
        ("unknown viseme", {"keys": [{"time": 0.0, "viseme": "XX"}]}, ["keys[0].viseme", "XX"]),
        ("fps true", {"fps": True, **VIS}, ["fps", "True"]),
        ("fps negative", {"fps": -30, **VIS}, ["fps", "-30"]),
        ("frame without fps", {"keys": [{"frame": 3, "viseme": "PP"}]}, ["keys[0].frame"]),
        ("time string", {"keys": [{"time": "0", "viseme": "PP"}]}, ["keys[0].time"]),
        ("time true", {"keys": [{"time": True, "viseme": "PP"}]}, ["keys[0].time"]),
        ("weight string", {"keys": [{"time": 0, "viseme": "PP", "weight": "1"}]},
         ["keys[0].weight"]),
        ("key not object", {"keys": [3]}, ["keys[0]"]),
        ("keys not a list", {"keys": {"a": 1}}, ["channels"]),
        ("no shapes in scene", VIS, ["viseme", "shapes"])]:
    case(f"viseme {name}", RUN + ["--track", "v.json"], ["v.json", *words],
         files={"v.json": json.dumps(doc)})

# -- motion clips (through [tracks].motion on the ball's free joint, nq = 7) -------------
CLIP = np.array([[0, 0, 0.3, 1, 0, 0, 0], [0, 0, 0.4, 1, 0, 0, 0]], dtype=float)
for name, arr, words in [
        ("zero quaternion", np.array([[0, 0, 0.3, 1, 0, 0, 0], [0, 0, 0.3, 0, 0, 0, 0]]),
         ["c.npy", "frame 1", "quaternion", "ball_free"]),
        ("wrong nq", CLIP[:, :5], ["c.npy", "5", "nq = 7"]),
        ("nan", np.where(CLIP == 0.4, np.nan, CLIP), ["c.npy"]),
        ("one dimension", CLIP[0], ["c.npy", "(F, nq)"])]:
    case(f"clip {name}", RUN, ["b.toml", *words], files={"c.npy": arr},
         toml=set_key("tracks", 'motion = "c.npy"\nfps = 30.0'))
case("clip npy without fps", RUN, ["b.toml", "fps"], files={"c.npy": CLIP},
     toml=set_key("tracks", 'motion = "c.npy"'))
case("clip not npy", RUN, ["b.toml", "c.npy"], files={"c.npy": "not numpy"},
     toml=set_key("tracks", 'motion = "c.npy"\nfps = 30.0'))
case("clip csv cell", RUN, ["c.csv:2", "abc"], files={"c.csv": "0,0,0,0.3,1,0,0,0\n0.1,abc\n"},
     toml=set_key("tracks", 'motion = "c.csv"'))

# -- failures after the run started: exit 3 with step and time ------------------------------
case("mocap track overflowing to inf", ["run", "b.xml", "--track", "h.csv", "--frames", "3",
                                        "--out", "x.rrd"],
     ["at step 1", "t = 0.0000 s", "mocap_pos[0] of body 'target'"], code=3, xml=MOCAP_XML,
     files={"h.csv": CSV_HEAD + "0,mocap/target/x,1.7e308\n1,mocap/target/x,-1.7e308\n"})
case("mocap track beyond any world", ["run", "b.xml", "--track", "h.csv", "--frames", "3",
                                      "--out", "x.rrd"],
     ["at step 1", "mocap_pos[0] of body 'target' = 1e+300"], code=3, xml=MOCAP_XML,
     files={"h.csv": CSV_HEAD + "0,mocap/target/x,1e300\n"})


def _materialise(tmp: Path, c: dict) -> None:
    xml = c["xml"] if c["xml"] is not None else BALL_XML
    (tmp / "b.xml").write_bytes(xml if isinstance(xml, bytes) else xml.encode())
    toml = c["toml"] if c["toml"] is not None else BALL_TOML
    if toml == "DIR":
        (tmp / "b.toml").mkdir()
    elif toml == "LINK":
        os.symlink(tmp / "gone.toml", tmp / "b.toml")
    else:
        (tmp / "b.toml").write_bytes(toml if isinstance(toml, bytes) else toml.encode())
    for name, content in c["files"].items():
        if name.endswith("/"):
            (tmp / name).mkdir()
        elif isinstance(content, np.ndarray):
            np.save(tmp / name, content)
        else:
            (tmp / name).write_bytes(content if isinstance(content, bytes) else content.encode())


def test_the_corpus_has_every_class_and_150_cases():
    assert len(CASES) >= 150, len(CASES)
    assert sum(c["code"] == 3 for c in CASES.values()) >= 2


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_gives_one_clear_line(tmp_path, monkeypatch, capsys, name):
    c = CASES[name]
    _materialise(tmp_path, c)
    monkeypatch.chdir(tmp_path)
    rc = main(c["argv"])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("flesh: error: "), err
    assert rc == c["code"], (rc, err)
    for w in c["words"]:
        assert w in lines[0], (w, lines[0])


def test_valid_inputs_the_old_checks_refused(tmp_path, monkeypatch, capsys):
    """A folder named like a bundled scene does not hide it; a channels JSON whose text
    contains "keys" is a channels file; a flesh-point group named by two points is a group."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ball").mkdir()  # as `--export ball` leaves it
    (tmp_path / "t.json").write_text(json.dumps(
        {"channels": {"keys": {"times": [0.0, 1.0], "values": [0.0, 1.0]}}}))
    assert main(["run", "ball", "--frames", "1", "--out", "v.rrd", "--track", "t.json",
                 "--summary", "v.json", "--no-progress"]) == 0, capsys.readouterr().err
    s = json.loads((tmp_path / "v.json").read_text())
    assert s["scene_file"] == str(MODELS.resolve() / "ball.xml") or s["scene_file"].endswith(
        str(Path("models") / "ball.xml"))
    shutil.rmtree(tmp_path / "ball")
    (tmp_path / "b.xml").write_text(BALL_XML)
    toml = fp(name='"j1"', group='"pair"') + "".join(
        f"{line}\n" for line in ["", "[[flesh_point]]", 'name = "j2"', 'parent = "ball"',
                                 "mass = 0.05", "frequency = 3.0", "damping_ratio = 0.2",
                                 "thickness = 0.03", 'group = "pair"'])
    (tmp_path / "b.toml").write_text(toml)
    assert main(["run", "b.xml", "--frames", "1", "--out", "w.rrd", "--no-progress"]) == 0, \
        capsys.readouterr().err


def test_a_file_named_like_a_bundled_scene_wins_and_says_so(tmp_path, monkeypatch, caplog):
    """A bare name that is a file here loads that file (an existing file wins), and the log
    says that the bundled scene of that name was not loaded: the MJCF error that follows
    (a recording left under that name, say) would otherwise read as a broken bundled scene."""
    from flesh.errors import SceneError
    from flesh.scene import load_scene

    monkeypatch.chdir(tmp_path)
    (tmp_path / "character").write_bytes(b"\x00\x98 not an MJCF")
    with caplog.at_level("WARNING", logger="flesh.scene"), pytest.raises(
            SceneError, match="UTF-8"):
        load_scene("character")
    assert "not the bundled scene" in caplog.text and str(tmp_path / "character") in caplog.text
    caplog.clear()
    (tmp_path / "mine").write_text(BALL_XML)  # not a bundled name: no warning
    load_scene("mine")
    assert "bundled" not in caplog.text
