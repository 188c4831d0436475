"""flesh: layered deformable models with implicit surfaces (Cani-Gascuel 1998) on MuJoCo.

In your own loop::

    import mujoco, flesh
    model = mujoco.MjModel.from_xml_path("ball.xml")
    data = mujoco.MjData(model)
    coat = flesh.attach(model, data, "ball.toml")   # or None: auto-coat
    mujoco.mj_step(model, data, nstep=100)           # flesh's forces are in every step
    skins = coat.meshes()                            # part name -> trimesh.Trimesh

or let flesh run the scene: ``flesh run ball`` (:class:`Simulation`).
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

from flesh.errors import FleshError, SceneError, SimulationError, SpecError

try:
    __version__ = version("flesh")
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0.0.0+unknown"

# name -> module: imported on first use (PEP 562), so ``flesh --version`` and the errors do
# not load the compiled kernels, and the recorder (rerun) only when asked for
_LAZY = {
    "Engine": "flesh.engine", "FrameReport": "flesh.engine", "attach": "flesh.engine",
    "attached": "flesh.engine", "Scene": "flesh.scene", "bundled_scenes": "flesh.scene",
    "load_scene": "flesh.scene", "Simulation": "flesh.sim", "Spec": "flesh.spec",
    "default_spec": "flesh.spec", "load_spec": "flesh.spec", "Recorder": "flesh.record",
}


def __getattr__(name):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'flesh' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)


__all__ = [
    "Engine",
    "FleshError",
    "FrameReport",
    "Recorder",
    "Scene",
    "SceneError",
    "SimulationError",
    "Simulation",
    "Spec",
    "SpecError",
    "__version__",
    "attach",
    "attached",
    "bundled_scenes",
    "default_spec",
    "load_scene",
    "load_spec",
]
