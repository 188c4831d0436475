"""The layer description: a TOML file beside an MJCF with the same stem (``scene.xml`` +
``scene.toml``), parsed and validated into frozen dataclasses.

This module owns the *syntax*: types, ranges, shapes, unknown keys. It does not know MuJoCo:
names of bodies, sites, geoms and tracks are checked against the model by
:mod:`flesh.scene`. Every error is a :class:`~flesh.errors.SceneError` naming the file and the
key, e.g. ``ball.toml: [contact].pressure: expected a number > 0, got "hard"``. Unknown keys
are errors (a typo must not be silently ignored); the message lists the valid keys.

Schema (every table and key is optional; defaults shown)::

    [layer]                   # the field (sections 2.1, 4.2)
    isovalue = 0.5            # c
    kernel = "poly"           # "poly" | "wyvill"
    influence = 2.0           # R = influence * thickness (> 1)
    stiffness = 0.0           # k = -F'(e), field units / m; poly only; 0 = default 2c/(R-e)
    site_prefix = "flesh_"    # sites whose name starts with it become skeletons ("" = none)
    site_group = -1           # sites in this MJCF group become skeletons (-1 = none)
    coat_geoms = false        # also coat every collidable primitive geom (auto-coat);
                              # true when the MJCF has no TOML beside it

    [[skeleton]]              # skeletons that are not sites: curves, triangles, tapered limbs
    name = "upper_lip"        # required, unique
    kind = "curve"            # "point" | "segment" | "curve" | "triangle"
    body = "lip_ctrl"         # the frame: a body ... (exactly one of body, site)
    # site = "lip_site"       # ... or a site (points are in the site frame)
    points = [[0, 0, 0], [0.01, 0, 0]]   # (n, 3) m; point 1, segment 2, curve >= 2, triangle 3
    radius = 0.004            # thickness e, m ... (exactly one of radius, radii)
    # radii = [0.004, 0.003]  # ... or one per point (segment/curve: tapered; e = max radii)
    smooth = false            # curve: Catmull-Rom through the points
    influence = 2.0           # optional per-skeleton override of [layer].influence
    stiffness = 0.0           # optional per-skeleton override of [layer].stiffness

    [groups]                  # group name -> skeleton names; a group's skeletons sum.
    torso = ["belly", "chest"]# skeletons not listed join the group named after their body

    [blend]
    auto = true               # blend groups along the body tree (parent-child, walking up
                              # through bodies without skeletons)
    pairs = [["torso", "arm_l"]]   # extra blending group pairs

    [exclude]
    pairs = [["head", "torso"]]    # group pairs that neither blend nor collide

    [contact]                 # section 3
    pressure = 1.0e5          # Pa per field unit: reaction pressure = pressure * (f - c)
    damping = 0.0             # Pa s/m: extra pressure per m/s of normal approach speed
    c1 = 0.5                  # propagation limit c1 as a fraction of c (c0 when anisotropic)
    bulge_height = 0.0        # h: maximal height of the dilation b(f2), field units (0 = off)
    bulge_peak = 0.5          # m as a fraction of the way from c1 to c
    anisotropy = false        # section 3.3: c1 varies with the relative velocity
    resolution = 16           # contact sampling: about resolution^3 points per contact box
    coarse = 8                # points per axis of the coarse detection grid
    obstacles = "uncoated"    # "uncoated" | "none" | ["floor", ...] (geom names)
    friction = 0.8            # Coulomb mu of every contact of the layer (default: MuJoCo's
                              # rule on the geoms' friction[0] and priority)
    friction_pairs = [["hand", "floor", 1.2]]  # mu of named pairs (groups, obstacle geoms)
    friction_damping = 0.5    # beta: slip velocity removed per step (flesh.friction)
    friction_stiffness = 0.09 # gamma = (omega h)^2 of the static-friction anchor

    [volume]                  # section 4
    enabled = false
    alpha = 1.0               # m/s per unit relative volume error
    beta = 0.0                # m per unit relative volume error rate
    rate = "render"           # "render" | "physics": how often volumes are measured
    rays = 100                # rays per skeleton for the local volumes (section 4.1)
    [[volume.target]]         # a track channel scales a skeleton's rest volume (muscles)
    skeleton = "biceps"
    track = "biceps_flex"

    [[flesh_point]]           # a mass point on a damped zero-length spring (section 5.1)
    name = "belly"            # required; the body, joints {name}_x|y|z, site {name}_site
    parent = "torso"          # required: body, or mocap control point
    pos = [0, 0, 0]           # rest position in the parent frame, m
    mass = 0.1                # kg, required
    frequency = 3.0           # Hz, required
    damping_ratio = 0.2       # required
    armature = 0.0            # kg
    gravcomp = 0.0            # 1 = no sag under gravity
    thickness = 0.05          # a point skeleton of this thickness rides it (0 = none)
    group = "torso"           # its skeleton's group (default: the parent body's group)

    [tracks]
    files = ["keys.csv"]      # track files (.csv / .json), paths relative to the TOML
    motion = "clip.npy"       # a qpos motion clip (.npy / .csv) of the MJCF without flesh points
    fps = 30.0                # of the motion clip (required for .npy)
    kinematic = false         # true: the clip drives qpos (the base is keyframed)
    interp = "linear"         # "linear" | "smooth"
    ends = "clamp"            # "clamp" | "loop"

    [visemes]                 # talking lips (section 5.2)
    file = "utterance.json"   # a viseme track
    control_points = ["lip_l", "lip_r"]   # mocap body names, P of them
    [visemes.shapes]          # viseme name -> (P, 3) offsets of the control points, m
    PP = [[0, 0, 0.002], [0, 0, -0.002]]

    [substance]               # a soft substance (section 6): particles, separation, fusion
    groups = ["dough"]        # layer groups made of particles (point skeletons, one per
                              # free-moving body); [] = every group
    stiffness = 100.0         # k, N/m: pair spring (repulsion below rest, attraction above)
    rest = 0.0                # r0, m: pair rest distance (0 = median neighbour distance)
    cutoff = 0.0              # rc, m: no interaction beyond (0 = 1.35 r0; must exceed r0)
    friction = 0.1            # mu, N s/m: pairwise relative-velocity damping
    fusion_threshold = 0.0    # N: contact force above which two components merge (0 = at once)

    [render]
    fps = 60.0
    skin = "marching_cubes"   # "marching_cubes" | "tracked"
    resolution = 64           # marching cubes cells along the longest axis (>= 8)
    color = [0.93, 0.73, 0.62, 1.0]  # skin RGBA in [0, 1] (RGB also accepted)
    camera = [[1.6, -1.6, 1.4], [0, 0, 0.8]]  # viewer eye and look-at point, m (default:
                              # from the scene's bounds)
    mesh = "body.obj"         # an artist mesh worn over the layer (OBJ/GLB/PLY, rest pose,
                              # world frame, m) with its UVs; or a table part = "file"

    [simulation]
    duration = 4.0            # s
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from flesh.errors import SceneError

__all__ = [
    "ContactSpec",
    "FleshPointSpec",
    "LayerSpec",
    "RenderSpec",
    "SkeletonSpec",
    "Spec",
    "SubstanceSpec",
    "TracksSpec",
    "VisemeSpec",
    "VolumeSpec",
    "VolumeTarget",
    "default_spec",
    "load_spec",
    "parse_spec",
]

KERNEL_FAMILIES = ("poly", "wyvill")
SKELETON_KINDS = ("point", "segment", "curve", "triangle")
_N_POINTS = {"point": (1, 1), "segment": (2, 2), "curve": (2, None), "triangle": (3, 3)}
OBSTACLE_MODES = ("uncoated", "none")
VOLUME_RATES = ("render", "physics")
SKINS = ("marching_cubes", "tracked")
INTERPS = ("linear", "smooth")
ENDS = ("clamp", "loop")
VISEME_NAMES = ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "I", "O",
                "U")  # same set as flesh.tracks.VISEMES (not imported: spec stays light)
MIN_RESOLUTION = 8  # coarser marching-cubes grids cannot resolve a sphere
# upper bounds of the size-like parameters: what a 2-core machine with a few GB holds
MAX_RESOLUTION = 512  # skin grid (resolution + pad)^3 float64 samples: about 1.1 GB at 512
MAX_CONTACT_RESOLUTION = 64  # contact sampling: 64^3 = 262k points (about 25 MB) per box
MAX_COARSE = 32  # coarse detection grid per axis
MAX_DURATION = 86_400.0  # s: one simulated day (frames and steps stay far from int overflow)
MIN_FPS = 1.0  # a slower render rate makes one frame seconds of physics with no output
MAX_FPS = 10_000.0  # also bounded by the physics rate 1/timestep (flesh.sim)
MAX_RAYS = 10_000  # rays per skeleton: (n, rays) float64 per march, about 80 kB each


# ============================================================================ records
@dataclass(frozen=True)
class LayerSpec:
    """``[layer]``: field parameters shared by every skeleton (sections 2.1, 4.2)."""

    isovalue: float = 0.5
    kernel: str = "poly"
    influence: float = 2.0
    stiffness: float = 0.0
    site_prefix: str = "flesh_"
    site_group: int = -1
    coat_geoms: bool = False


@dataclass(frozen=True)
class SkeletonSpec:
    """One ``[[skeleton]]`` entry; points in the frame of ``body`` or ``site``.

    Attributes:
        key: where it was given, e.g. ``[[skeleton]][2]`` (for messages).
        points: (n, 3) as nested tuples, m.
        radius: thickness e, m, or None when ``radii`` is given.
        radii: per-point radii, m, or None.
        influence, stiffness: per-skeleton overrides, None = the layer's.
    """

    name: str
    kind: str
    points: tuple[tuple[float, float, float], ...]
    body: str | None = None
    site: str | None = None
    radius: float | None = None
    radii: tuple[float, ...] | None = None
    smooth: bool = False
    influence: float | None = None
    stiffness: float | None = None
    key: str = ""


@dataclass(frozen=True)
class ContactSpec:
    """``[contact]`` (section 3). See the module docstring for units.

    ``obstacles`` is ``"uncoated"``, ``"none"`` or a tuple of geom names.
    """

    pressure: float = 1.0e5
    damping: float = 0.0
    c1: float = 0.5
    bulge_height: float = 0.0
    bulge_peak: float = 0.5
    anisotropy: bool = False
    obstacles: str | tuple[str, ...] = "uncoated"
    resolution: int = 16
    coarse: int = 8
    friction: float | None = None
    friction_pairs: tuple[tuple[str, str, float], ...] = ()
    friction_damping: float = 0.5
    friction_stiffness: float = 0.09

    def c1_value(self, c: float) -> float:
        """Absolute c1 (or c0 when anisotropic) for isovalue c."""
        return self.c1 * c

    def m_value(self, c: float) -> float:
        """Absolute m in (c1, c) for isovalue c."""
        c1 = self.c1_value(c)
        return c1 + self.bulge_peak * (c - c1)


@dataclass(frozen=True)
class VolumeTarget:
    """``[[volume.target]]``: track channel ``track`` scales the rest volume of ``skeleton``."""

    skeleton: str
    track: str
    key: str = ""


@dataclass(frozen=True)
class VolumeSpec:
    """``[volume]`` (section 4.2): PD control of local volumes."""

    enabled: bool = False
    alpha: float = 1.0
    beta: float = 0.0
    rate: str = "render"
    targets: tuple[VolumeTarget, ...] = ()
    rays: int = 100


@dataclass(frozen=True)
class FleshPointSpec:
    """``[[flesh_point]]``; the keyword arguments of :func:`flesh.fleshpoints.add_flesh_points`
    plus an optional point skeleton (``thickness`` > 0) in ``group``."""

    name: str
    parent: str
    mass: float
    frequency: float
    damping_ratio: float
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    armature: float = 0.0
    gravcomp: float = 0.0
    thickness: float = 0.0
    group: str | None = None
    key: str = ""

    def as_kwargs(self) -> dict:
        """The entry for :func:`flesh.fleshpoints.add_flesh_points`."""
        return dict(name=self.name, parent=self.parent, pos=self.pos, mass=self.mass,
                    frequency=self.frequency, damping_ratio=self.damping_ratio,
                    armature=self.armature, gravcomp=self.gravcomp)


@dataclass(frozen=True)
class TracksSpec:
    """``[tracks]``: paths are resolved against the TOML's folder."""

    files: tuple[Path, ...] = ()
    motion: Path | None = None
    fps: float | None = None
    kinematic: bool = False
    interp: str = "linear"
    ends: str = "clamp"


@dataclass(frozen=True)
class VisemeSpec:
    """``[visemes]``: a viseme track moving mocap control points (section 5.2).

    Attributes:
        shapes: (viseme name, (P, 3) offsets as nested tuples) pairs.
    """

    file: Path | None = None
    control_points: tuple[str, ...] = ()
    shapes: tuple[tuple[str, tuple[tuple[float, float, float], ...]], ...] = ()


@dataclass(frozen=True)
class SubstanceSpec:
    """``[substance]`` (section 6): the particle system of a soft substance.

    Attributes:
        groups: names of the layer groups made of particles (point skeletons, one per
            free-moving body).
        stiffness: k, N/m, pair spring stiffness.
        rest: r0, m, pair rest distance (0: the median nearest-neighbour distance at load).
        cutoff: rc, m, beyond which particles do not interact (0: ``DEFAULT_CUTOFF`` r0 of
            :mod:`flesh.substance`).
        friction: mu, N s/m, pairwise relative-velocity damping.
        fusion_threshold: N; contact force above which two particle groups merge (0: at once).
    """

    groups: tuple[str, ...] = ()
    stiffness: float = 100.0
    rest: float = 0.0
    cutoff: float = 0.0
    friction: float = 0.1
    fusion_threshold: float = 0.0


@dataclass(frozen=True)
class RenderSpec:
    """``[render]``."""

    fps: float = 60.0
    skin: str = "marching_cubes"
    resolution: int = 64
    color: tuple[float, ...] | None = None  # skin RGBA in [0, 1]; None: the recorder's default
    camera: tuple[tuple[float, ...], tuple[float, ...]] | None = None  # eye, look-at; m
    # artist meshes (flesh.artist): (part name or "" for the layer's only part, file) pairs
    mesh: tuple[tuple[str, Path], ...] = ()


@dataclass(frozen=True)
class Spec:
    """A whole layer description.

    Attributes:
        path: the TOML file, or None for the default (auto-coat) description.
        groups: (group name, skeleton names) pairs, in file order.
        blend_auto: derive blend pairs from the body tree.
        blend: extra blending group pairs.
        exclude: group pairs that neither blend nor collide.
        duration: ``[simulation].duration``, s.
    """

    path: Path | None = None
    layer: LayerSpec = field(default_factory=LayerSpec)
    skeletons: tuple[SkeletonSpec, ...] = ()
    groups: tuple[tuple[str, tuple[str, ...]], ...] = ()
    blend_auto: bool = True
    blend: tuple[tuple[str, str], ...] = ()
    exclude: tuple[tuple[str, str], ...] = ()
    contact: ContactSpec = field(default_factory=ContactSpec)
    volume: VolumeSpec = field(default_factory=VolumeSpec)
    flesh_points: tuple[FleshPointSpec, ...] = ()
    tracks: TracksSpec = field(default_factory=TracksSpec)
    visemes: VisemeSpec = field(default_factory=VisemeSpec)
    render: RenderSpec = field(default_factory=RenderSpec)
    duration: float = 4.0
    substance: SubstanceSpec | None = None

    @property
    def label(self) -> str:
        """How messages name the description."""
        return str(self.path) if self.path is not None else "(auto-coat)"


def default_spec() -> Spec:
    """The description of an MJCF with no TOML: auto-coat its geoms (see :mod:`flesh.scene`)."""
    return Spec(layer=LayerSpec(coat_geoms=True))


# ============================================================================ parsing helpers
def show(v: object) -> str:
    """A value as TOML would write it (strings double-quoted, booleans lower case)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, dict):
        return "a table"
    return repr(v)


def close_matches(name: str, candidates) -> str:
    """``"; did you mean 'x', 'y'?"`` or ``""``."""
    m = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=3, cutoff=0.6)
    return f"; did you mean {', '.join(repr(x) for x in m)}?" if m else ""


def _is_num(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


class _Table:
    """A TOML table being read: typed getters that raise SceneError naming file and key."""

    def __init__(self, file: str, where: str, data: object, valid: tuple[str, ...]):
        self.file, self.where = file, where
        if not isinstance(data, dict):
            raise SceneError(f"{file}: {where}: expected a table, got {show(data)}")
        self.data = data
        unknown = [k for k in data if k not in valid]
        if unknown:
            k = unknown[0]
            raise SceneError(
                f"{file}: {where}: unknown key {show(k)}{close_matches(k, valid)} "
                f"(valid keys: {', '.join(valid)})")

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def fail(self, k: str, expected: str, got: object) -> SceneError:
        return SceneError(f"{self.file}: {self.key(k)}: expected {expected}, got {show(got)}")

    def has(self, k: str) -> bool:
        return k in self.data

    def number(self, k, default=None, *, lo=None, hi=None, lo_open=False, hi_open=False,
               required=False):
        if k not in self.data:
            if required:
                raise SceneError(f"{self.file}: {self.where}: missing required key {show(k)}")
            return default
        v = self.data[k]
        parts = []
        if lo is not None:
            parts.append(f"{'>' if lo_open else '>='} {lo:g}")
        if hi is not None:
            parts.append(f"{'<' if hi_open else '<='} {hi:g}")
        what = "a number" + (" " + " and ".join(parts) if parts else "")
        if not _is_num(v):
            raise self.fail(k, what, v)
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise self.fail(k, what, v)
        if hi is not None and (v >= hi if hi_open else v > hi):
            raise self.fail(k, what, v)
        return float(v)

    def integer(self, k, default, *, lo=None, hi=None, why=""):
        if k not in self.data:
            return default
        v = self.data[k]
        what = "an integer" + (f" >= {lo}" if lo is not None else "") + (
            f"{' and' if lo is not None else ''} <= {hi}{why}" if hi is not None else "")
        if (not isinstance(v, int) or isinstance(v, bool) or (lo is not None and v < lo)
                or (hi is not None and v > hi)):
            raise self.fail(k, what, v)
        return int(v)

    def boolean(self, k, default):
        if k not in self.data:
            return default
        v = self.data[k]
        if not isinstance(v, bool):
            raise self.fail(k, "true or false", v)
        return v

    def string(self, k, default=None, *, choices=None, required=False, nonempty=False):
        if k not in self.data:
            if required:
                raise SceneError(f"{self.file}: {self.where}: missing required key {show(k)}")
            return default
        v = self.data[k]
        if choices is not None:
            if v not in choices:
                raise self.fail(k, "one of " + ", ".join(show(c) for c in choices), v)
            return v
        if not isinstance(v, str) or (nonempty and not v):
            raise self.fail(k, "a non-empty string" if nonempty else "a string", v)
        return v

    def names(self, k, v=None, *, default=()):
        if k not in self.data and v is None:
            return default
        v = self.data[k] if v is None else v
        if not isinstance(v, list) or not all(isinstance(s, str) and s for s in v):
            raise self.fail(k, "a list of names (non-empty strings)", v)
        return tuple(v)

    def vector(self, k, n, default=None, v=None):
        if k not in self.data and v is None:
            return default
        v = self.data[k] if v is None else v
        if not isinstance(v, list) or len(v) != n or not all(_is_num(x) for x in v):
            raise self.fail(k, f"a list of {n} numbers", v)
        return tuple(float(x) for x in v)

    def points(self, k, n_min, n_max, *, required=False):
        if k not in self.data:
            if required:
                raise SceneError(f"{self.file}: {self.where}: missing required key {show(k)}")
            return None
        v = self.data[k]
        count = (f"{n_min}" if n_min == n_max else
                 f"{n_min} or more" if n_max is None else f"{n_min} to {n_max}")
        what = f"a list of {count} [x, y, z] points"
        ok = isinstance(v, list) and len(v) >= n_min and (n_max is None or len(v) <= n_max)
        ok = ok and all(isinstance(p, list) and len(p) == 3 and all(_is_num(x) for x in p)
                        for p in v)
        if not ok:
            raise self.fail(k, what, v)
        return tuple(tuple(float(x) for x in p) for p in v)

    def pairs(self, k):
        if k not in self.data:
            return ()
        v = self.data[k]
        ok = isinstance(v, list) and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(s, str) and s for s in p)
            and p[0] != p[1] for p in v)
        if not ok:
            raise self.fail(k, "a list of [name, name] pairs of two different names", v)
        return tuple((p[0], p[1]) for p in v)

    def path(self, k, base: Path):
        s = self.string(k, nonempty=True)
        return None if s is None else (base / s)


def _array_of_tables(file: str, name: str, v: object) -> list:
    if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
        raise SceneError(f"{file}: [[{name}]]: expected an array of tables "
                         f"([[{name}]] entries), got {show(v)}")
    return v


# ============================================================================ sections
_TOP = ("layer", "skeleton", "groups", "blend", "exclude", "contact", "volume", "flesh_point",
        "tracks", "visemes", "render", "simulation", "substance")


def _layer(f, d) -> LayerSpec:
    t = _Table(f, "[layer]", d, ("isovalue", "kernel", "influence", "stiffness", "site_prefix",
                                 "site_group", "coat_geoms"))
    kernel = t.string("kernel", "poly", choices=KERNEL_FAMILIES)
    stiffness = t.number("stiffness", 0.0, lo=0.0)
    if kernel == "wyvill" and stiffness:
        raise t.fail("stiffness", "0 (the wyvill kernel derives its stiffness)", stiffness)
    return LayerSpec(
        isovalue=t.number("isovalue", 0.5, lo=0.0, lo_open=True),
        kernel=kernel,
        influence=t.number("influence", 2.0, lo=1.0, lo_open=True),
        stiffness=stiffness,
        site_prefix=t.string("site_prefix", "flesh_"),
        site_group=t.integer("site_group", -1, lo=-1),
        coat_geoms=t.boolean("coat_geoms", False),
    )


def _skeleton(f, i, d, layer: LayerSpec) -> SkeletonSpec:
    where = f"[[skeleton]][{i}]"
    t = _Table(f, where, d, ("name", "kind", "body", "site", "points", "radius", "radii",
                             "smooth", "influence", "stiffness"))
    name = t.string("name", required=True, nonempty=True)
    kind = t.string("kind", "point", choices=SKELETON_KINDS)
    body = t.string("body", nonempty=True)
    site = t.string("site", nonempty=True)
    if (body is None) == (site is None):
        raise SceneError(f"{f}: {where}: expected exactly one of 'body' or 'site' (the frame "
                         f"the skeleton rides on), got {'both' if body else 'neither'}")
    n_min, n_max = _N_POINTS[kind]
    pts = t.points("points", n_min, n_max, required=kind != "point")
    if pts is None:
        pts = ((0.0, 0.0, 0.0),)
    radius = t.number("radius", lo=0.0, lo_open=True)
    radii = None
    if t.has("radii"):
        v = t.data["radii"]
        if not isinstance(v, list) or len(v) != len(pts) or not all(
                _is_num(x) and x > 0 for x in v):
            raise t.fail("radii", f"a list of {len(pts)} numbers > 0 (one per point)", v)
        radii = tuple(float(x) for x in v)
    if (radius is None) == (radii is None):
        raise SceneError(f"{f}: {where}: expected exactly one of 'radius' or 'radii', got "
                         f"{'both' if radius is not None else 'neither'}")
    if radii is not None and kind in ("point", "triangle") and len(set(radii)) > 1:
        raise t.fail("radii", f"equal radii (a {kind} has one thickness)", list(radii))
    stiffness = t.number("stiffness", lo=0.0)
    if stiffness and layer.kernel == "wyvill":
        raise t.fail("stiffness", "0 (the wyvill kernel derives its stiffness)", stiffness)
    return SkeletonSpec(
        name=name, kind=kind, points=pts, body=body, site=site, radius=radius, radii=radii,
        smooth=t.boolean("smooth", False),
        influence=t.number("influence", lo=1.0, lo_open=True), stiffness=stiffness, key=where)


def _groups(f, d) -> tuple:
    if not isinstance(d, dict):
        raise SceneError(f"{f}: [groups]: expected a table of group name -> skeleton names, "
                         f"got {show(d)}")
    t = _Table(f, "[groups]", d, tuple(d))
    return tuple((g, t.names(g)) for g in d)


def _contact(f, d) -> ContactSpec:
    t = _Table(f, "[contact]", d, ("pressure", "damping", "c1", "bulge_height", "bulge_peak",
                                   "anisotropy", "obstacles", "resolution", "coarse",
                                   "friction", "friction_pairs", "friction_damping",
                                   "friction_stiffness"))
    obstacles = t.data.get("obstacles", "uncoated")
    if isinstance(obstacles, list):
        obstacles = t.names("obstacles")
    elif obstacles not in OBSTACLE_MODES:
        raise t.fail("obstacles", '"uncoated", "none" or a list of geom names', obstacles)
    return ContactSpec(
        pressure=t.number("pressure", 1.0e5, lo=0.0, lo_open=True),
        damping=t.number("damping", 0.0, lo=0.0),
        c1=t.number("c1", 0.5, lo=0.0, hi=1.0, hi_open=True),
        bulge_height=t.number("bulge_height", 0.0, lo=0.0),
        bulge_peak=t.number("bulge_peak", 0.5, lo=0.0, hi=1.0, lo_open=True, hi_open=True),
        anisotropy=t.boolean("anisotropy", False),
        obstacles=obstacles,
        resolution=t.integer("resolution", 16, lo=4, hi=MAX_CONTACT_RESOLUTION,
                             why=" (about resolution^3 sample points per contact)"),
        coarse=t.integer("coarse", 8, lo=2, hi=MAX_COARSE),
        friction=t.number("friction", None, lo=0.0),
        friction_pairs=_friction_pairs(t),
        friction_damping=t.number("friction_damping", 0.5, lo=0.0, hi=2.0, hi_open=True),
        friction_stiffness=t.number("friction_stiffness", 0.09, lo=0.0, hi=1.0),
    )


def _friction_pairs(t: _Table) -> tuple:
    """``friction_pairs = [[name, name, mu], ...]`` (names checked by the scene)."""
    if not t.has("friction_pairs"):
        return ()
    v = t.data["friction_pairs"]
    ok = isinstance(v, list) and all(
        isinstance(p, list) and len(p) == 3 and all(isinstance(x, str) and x for x in p[:2])
        and p[0] != p[1] and _is_num(p[2]) and p[2] >= 0 for p in v)
    if not ok:
        raise t.fail("friction_pairs", "a list of [name, name, mu >= 0] with two different "
                     "names", v)
    return tuple((p[0], p[1], float(p[2])) for p in v)


def _volume(f, d) -> VolumeSpec:
    t = _Table(f, "[volume]", d, ("enabled", "alpha", "beta", "rate", "target", "rays"))
    targets = []
    for i, e in enumerate(_array_of_tables(f, "volume.target", t.data.get("target", []))):
        tt = _Table(f, f"[[volume.target]][{i}]", e, ("skeleton", "track"))
        targets.append(VolumeTarget(tt.string("skeleton", required=True, nonempty=True),
                                    tt.string("track", required=True, nonempty=True),
                                    key=tt.where))
    return VolumeSpec(
        enabled=t.boolean("enabled", False), alpha=t.number("alpha", 1.0, lo=0.0),
        beta=t.number("beta", 0.0, lo=0.0), rate=t.string("rate", "render", choices=VOLUME_RATES),
        targets=tuple(targets), rays=t.integer("rays", 100, lo=8, hi=MAX_RAYS))


def _flesh_point(f, i, d) -> FleshPointSpec:
    t = _Table(f, f"[[flesh_point]][{i}]", d, (
        "name", "parent", "pos", "mass", "frequency", "damping_ratio", "armature", "gravcomp",
        "thickness", "group"))
    return FleshPointSpec(
        name=t.string("name", required=True, nonempty=True),
        parent=t.string("parent", required=True, nonempty=True),
        mass=t.number("mass", lo=0.0, lo_open=True, required=True),
        frequency=t.number("frequency", lo=0.0, lo_open=True, required=True),
        damping_ratio=t.number("damping_ratio", lo=0.0, required=True),
        pos=t.vector("pos", 3, (0.0, 0.0, 0.0)),
        armature=t.number("armature", 0.0, lo=0.0),
        gravcomp=t.number("gravcomp", 0.0, lo=0.0, hi=1.0),
        thickness=t.number("thickness", 0.0, lo=0.0),
        group=t.string("group", nonempty=True),
        key=t.where,
    )


def _tracks(f, d, base: Path) -> TracksSpec:
    t = _Table(f, "[tracks]", d, ("files", "motion", "fps", "kinematic", "interp", "ends"))
    files = tuple(base / s for s in t.names("files"))
    motion = t.path("motion", base)
    fps = t.number("fps", lo=0.0, lo_open=True, hi=1e6)
    if motion is not None and motion.suffix.lower() == ".npy" and fps is None:
        raise SceneError(f"{f}: [tracks].fps: a .npy motion clip needs its frame rate, "
                         f"expected a number > 0, got nothing")
    kinematic = t.boolean("kinematic", False)
    if kinematic and motion is None:
        raise SceneError(f"{f}: [tracks].kinematic: true needs [tracks].motion")
    return TracksSpec(files=files, motion=motion, fps=fps, kinematic=kinematic,
                      interp=t.string("interp", "linear", choices=INTERPS),
                      ends=t.string("ends", "clamp", choices=ENDS))


def _visemes(f, d, base: Path) -> VisemeSpec:
    t = _Table(f, "[visemes]", d, ("file", "control_points", "shapes"))
    cps = t.names("control_points")
    shapes = []
    if "shapes" in t.data:
        st = _Table(f, "[visemes.shapes]", t.data["shapes"], VISEME_NAMES)
        if not cps and st.data:
            raise SceneError(f"{f}: [visemes].control_points: viseme shapes need the control "
                             f"points they move, expected a list of mocap body names")
        for v in st.data:
            shapes.append((v, st.points(v, len(cps), len(cps))))
    return VisemeSpec(file=t.path("file", base), control_points=cps, shapes=tuple(shapes))


def _substance(f, d) -> SubstanceSpec | None:
    if d is None:
        return None
    t = _Table(f, "[substance]", d, ("groups", "stiffness", "rest", "cutoff", "friction",
                                     "fusion_threshold"))
    rest = t.number("rest", 0.0, lo=0.0)
    cutoff = t.number("cutoff", 0.0, lo=0.0)
    if rest > 0 and cutoff > 0 and cutoff <= rest:
        raise t.fail("cutoff", f"a number > rest = {rest:g} m (or 0)", cutoff)
    return SubstanceSpec(
        groups=t.names("groups"), stiffness=t.number("stiffness", 100.0, lo=0.0, lo_open=True),
        rest=rest, cutoff=cutoff, friction=t.number("friction", 0.1, lo=0.0),
        fusion_threshold=t.number("fusion_threshold", 0.0, lo=0.0))


def _render(f, d, base: Path) -> RenderSpec:
    t = _Table(f, "[render]", d, ("fps", "skin", "resolution", "color", "camera", "mesh"))
    mesh = ()
    if "mesh" in t.data:
        v = t.data["mesh"]
        if isinstance(v, str) and v:
            mesh = (("", base / v),)
        elif isinstance(v, dict) and v and all(isinstance(x, str) and x for x in v.values()):
            mesh = tuple((str(k), base / x) for k, x in v.items())
        else:
            raise t.fail("mesh", 'a mesh file ("body.obj") or a table part = file', v)
    color = None
    if "color" in t.data:
        v = t.data["color"]
        n = len(v) if isinstance(v, list) else 0
        color = t.vector("color", 4 if n == 4 else 3)
        if not all(0.0 <= x <= 1.0 for x in color):
            raise t.fail("color", "RGB or RGBA numbers in [0, 1]", v)
    camera = None
    if "camera" in t.data:
        v = t.data["camera"]
        if not isinstance(v, list) or len(v) != 2:
            raise t.fail("camera", "[[eye x, y, z], [look-at x, y, z]] in m", v)
        camera = (t.vector("camera", 3, v=v[0]), t.vector("camera", 3, v=v[1]))
    return RenderSpec(fps=t.number("fps", 60.0, lo=MIN_FPS, hi=MAX_FPS),
                      skin=t.string("skin", "marching_cubes", choices=SKINS),
                      resolution=t.integer("resolution", 64, lo=MIN_RESOLUTION, hi=MAX_RESOLUTION,
                                           why=" (about 1 GB of samples at the maximum)"),
                      color=color, camera=camera, mesh=mesh)


def parse_spec(doc: Mapping, path: str | Path | None = None) -> Spec:
    """Validate a parsed TOML document.

    Args:
        doc: the ``tomllib`` document.
        path: its file (names it in messages; relative paths inside resolve against its
            folder). None: the current folder, messages say ``(layer description)``.

    Raises:
        SceneError: naming the file and the key.
    """
    p = Path(path) if path is not None else None
    f = str(p) if p is not None else "(layer description)"
    base = p.parent if p is not None else Path(".")
    _Table(f, "top level", dict(doc), _TOP)
    layer = _layer(f, doc.get("layer", {}))
    skels = tuple(_skeleton(f, i, e, layer) for i, e in
                  enumerate(_array_of_tables(f, "skeleton", doc.get("skeleton", []))))
    seen: dict[str, str] = {}
    for s in skels:
        if s.name in seen:
            raise SceneError(f"{f}: {s.key}.name: skeleton name {show(s.name)} is already used "
                             f"by {seen[s.name]}")
        seen[s.name] = s.key
    blend = _Table(f, "[blend]", doc.get("blend", {}), ("auto", "pairs"))
    exclude = _Table(f, "[exclude]", doc.get("exclude", {}), ("pairs",))
    sim = _Table(f, "[simulation]", doc.get("simulation", {}), ("duration",))
    fps = tuple(_flesh_point(f, i, e) for i, e in
                enumerate(_array_of_tables(f, "flesh_point", doc.get("flesh_point", []))))
    return Spec(
        path=p, layer=layer, skeletons=skels, groups=_groups(f, doc.get("groups", {})),
        blend_auto=blend.boolean("auto", True), blend=blend.pairs("pairs"),
        exclude=exclude.pairs("pairs"), contact=_contact(f, doc.get("contact", {})),
        volume=_volume(f, doc.get("volume", {})), flesh_points=fps,
        tracks=_tracks(f, doc.get("tracks", {}), base),
        visemes=_visemes(f, doc.get("visemes", {}), base),
        render=_render(f, doc.get("render", {}), base),
        duration=sim.number("duration", 4.0, lo=0.0, lo_open=True, hi=MAX_DURATION),
        substance=_substance(f, doc.get("substance")),
    )


def read_utf8(path: str | Path, what: str) -> str:
    """A text file's contents; SceneError naming the file when unreadable or not UTF-8."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(f"{p}: {what} must be UTF-8 text, got byte 0x{e.object[e.start]:02x} "
                         f"at offset {e.start}") from e
    except OSError as e:
        raise SceneError(f"{p}: cannot read the {what}: {e.strerror or e}") from e


def load_spec(path: str | Path) -> Spec:
    """Read and validate a layer description TOML file.

    Raises:
        SceneError: unreadable file, TOML syntax error (with its line and column), or an
            invalid key (naming the file and the key).
    """
    p = Path(path)
    text = read_utf8(p, "layer description")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{p}: TOML syntax error: {e}") from e
    return parse_spec(doc, p)
