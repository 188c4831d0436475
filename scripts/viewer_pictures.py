"""Pictures of every bundled scene from the real Rerun viewer, for the README.

Runs each scene to a chosen simulated time and records only that frame (the viewer plays a
recording from its start, so a one-frame timeline shows that moment), with the scene's
blueprint camera, then photographs it with ``viewer-shot`` (the Rerun viewer under Xvfb with
software Vulkan; see DESIGN.md). Writes ``docs/images/viewer_<scene>.png``.

    pip install -e ".[docs]" && python scripts/viewer_pictures.py [SCENE ...] [--shot TOOL]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "images"
SHOT = ROOT.parent / "shared" / "tools" / "viewer-shot"
SHOT_ATTEMPTS = 3

# scene -> (simulated time of the picture, s; render rate of the recording, frames/s)
MOMENTS = {
    "character": (2.5, 20.0),    # the right hand pressed into the belly
    "lips": (3.1, 20.0),         # the lips closed on the cigarette
    "ball": (1.5, 20.0),         # at rest on the floor
    "fusion": (2.0, 20.0),       # pressed by the plates
    "pliers": (2.5, 60.0),       # held up by the teeth (at its own 60 fps: at 20 it slips)
    "grip": (2.0, 20.0),         # the capsule held up between the finger pads
    "block": (0.2, 60.0),        # the sphere in the block
    "block_right": (0.2, 60.0),
    "block_flex": (0.2, 60.0),   # MuJoCo's flexcomp block (the baseline), auto-coated view
    "character_body": (2.5, 20.0),  # the bundled artist mesh worn, the hand on the belly
}
# pictures of a scene wearing an artist mesh: picture -> (scene, mesh beside its MJCF)
ARTIST = {"character_body": ("character", "character_body.obj")}


def record(name: str, t_end: float, fps: float, path: Path) -> float:
    """Run a bundled scene to ``t_end`` with a recording; returns the simulated time."""
    from flesh.record import Recorder
    from flesh.scene import bundled_scenes, load_scene
    from flesh.sim import Simulation

    mesh = None
    if name in ARTIST:
        name, file = ARTIST[name]
        mesh = bundled_scenes()[name].parent / file
    with Recorder(path) as rec:  # static geoms, camera
        sim = Simulation(load_scene(name), fps=fps, recorder=rec, mesh=mesh)
        sim.recorder = None
        frame_time = sim.steps_per_frame * float(sim.model.opt.timestep)
        while sim.data.time < t_end - frame_time - 1e-9:
            sim.render_frame()
        sim.recorder = rec
        sim.render_frame()
    return float(sim.data.time)


def _shrink(png: Path, width: int = 1200) -> None:
    """The viewer renders at twice the window size: keep the README's pictures light."""
    from PIL import Image

    with Image.open(png) as im:
        if im.width > width:
            im = im.resize((width, round(im.height * width / im.width)), Image.LANCZOS)
        im.convert("RGB").save(png, optimize=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", default=sorted(MOMENTS))
    ap.add_argument("--shot", type=Path, default=SHOT, help="the viewer-shot tool")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenes:
            t_end, fps = MOMENTS[name]
            rrd = Path(tmp) / f"{name}.rrd"
            t0 = time.perf_counter()
            t = record(name, t_end, fps, rrd)
            png = OUT / f"viewer_{name}.png"
            for _ in range(SHOT_ATTEMPTS):  # the software viewer can time out under load
                r = subprocess.run([str(args.shot), str(rrd), str(png), "1200x800"],
                                   stdout=subprocess.DEVNULL)
                if r.returncode == 0:
                    break
            else:
                print(f"{name}: the viewer wrote no picture ({SHOT_ATTEMPTS} attempts)",
                      file=sys.stderr)
                continue
            _shrink(png)
            print(f"{png.relative_to(ROOT)}: t = {t:.2f} s ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
