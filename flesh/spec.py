"""The layer description: a TOML file beside an MJCF with the same stem (``scene.xml`` +
``scene.toml``), parsed and validated into frozen dataclasses.

This module owns the *syntax*: types, ranges, shapes, unknown keys. It does not know MuJoCo:
names of bodies, sites, geoms and tracks are checked against the model by
:mod:`flesh.scene`. Every error is a :class:`~flesh.errors.SceneError` naming the file and the
key, e.g. ``ball.toml: [contact].pressure: expected a number > 0, got "hard"``. Unknown keys
are errors (a typo must not be silently ignored); the message lists the valid keys.

Every key (type, range, default, meaning) is declared once in :mod:`flesh.keys`; the
parser reads the simple keys through those declarations (:meth:`_Table.get`) and checks the
structured ones (points, radii, obstacles, friction pairs, colour, camera, viseme shapes) with
its own code. The README's key table and ``flesh/flesh.schema.json`` come from the same
declarations.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from flesh.errors import SceneError
from flesh.keys import (  # re-exported: flesh.spec is where callers look
    ENDS,
    INTERPS,
    KERNEL_FAMILIES,
    MAX_COARSE,
    MAX_CONTACT_RESOLUTION,
    MAX_DURATION,
    MAX_FPS,
    MAX_RAYS,
    MAX_RESOLUTION,
    MIN_FPS,
    MIN_RESOLUTION,
    OBSTACLE_MODES,
    SECTIONS,
    SKELETON_KINDS,
    SKINS,
    VISEME_NAMES,
    VOLUME_RATES,
    default,
)

__all__ = [  # and the constants of flesh.keys, which callers import from here
    "ENDS",
    "INTERPS",
    "KERNEL_FAMILIES",
    "MAX_COARSE",
    "MAX_CONTACT_RESOLUTION",
    "MAX_DURATION",
    "MAX_FPS",
    "MAX_RAYS",
    "MAX_RESOLUTION",
    "MIN_FPS",
    "MIN_RESOLUTION",
    "OBSTACLE_MODES",
    "SKELETON_KINDS",
    "SKINS",
    "VISEME_NAMES",
    "VOLUME_RATES",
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

_N_POINTS = {"point": (1, 1), "segment": (2, 2), "curve": (2, None), "triangle": (3, 3)}


# ============================================================================ records
@dataclass(frozen=True)
class LayerSpec:
    """``[layer]``: field parameters shared by every skeleton (sections 2.1, 4.2)."""

    isovalue: float = default("layer", "isovalue")
    kernel: str = default("layer", "kernel")
    influence: float = default("layer", "influence")
    stiffness: float = default("layer", "stiffness")
    site_prefix: str = default("layer", "site_prefix")
    site_group: int = default("layer", "site_group")
    coat_geoms: bool = default("layer", "coat_geoms")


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

    pressure: float = default("contact", "pressure")
    damping: float = default("contact", "damping")
    c1: float = default("contact", "c1")
    bulge_height: float = default("contact", "bulge_height")
    bulge_peak: float = default("contact", "bulge_peak")
    anisotropy: bool = default("contact", "anisotropy")
    obstacles: str | tuple[str, ...] = default("contact", "obstacles")
    resolution: int = default("contact", "resolution")
    coarse: int = default("contact", "coarse")
    friction: float | None = default("contact", "friction")
    friction_pairs: tuple[tuple[str, str, float], ...] = default("contact", "friction_pairs")
    friction_damping: float = default("contact", "friction_damping")
    friction_stiffness: float = default("contact", "friction_stiffness")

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

    enabled: bool = default("volume", "enabled")
    alpha: float = default("volume", "alpha")
    beta: float = default("volume", "beta")
    rate: str = default("volume", "rate")
    targets: tuple[VolumeTarget, ...] = ()
    rays: int = default("volume", "rays")


@dataclass(frozen=True)
class FleshPointSpec:
    """``[[flesh_point]]``; the keyword arguments of :func:`flesh.fleshpoints.add_flesh_points`
    plus an optional point skeleton (``thickness`` > 0) in ``group``."""

    name: str
    parent: str
    mass: float
    frequency: float
    damping_ratio: float
    pos: tuple[float, float, float] = default("[[flesh_point]]", "pos")
    armature: float = default("[[flesh_point]]", "armature")
    gravcomp: float = default("[[flesh_point]]", "gravcomp")
    thickness: float = default("[[flesh_point]]", "thickness")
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
    fps: float | None = default("tracks", "fps")
    kinematic: bool = default("tracks", "kinematic")
    interp: str = default("tracks", "interp")
    ends: str = default("tracks", "ends")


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
    stiffness: float = default("substance", "stiffness")
    rest: float = default("substance", "rest")
    cutoff: float = default("substance", "cutoff")
    friction: float = default("substance", "friction")
    fusion_threshold: float = default("substance", "fusion_threshold")


@dataclass(frozen=True)
class RenderSpec:
    """``[render]``."""

    fps: float = default("render", "fps")
    skin: str = default("render", "skin")
    resolution: int = default("render", "resolution")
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

    def __init__(self, file: str, where: str, data: object, valid, section: str | None = None):
        self.file, self.where = file, where
        self.decl = SECTIONS[section] if section is not None else {}
        valid = tuple(self.decl) if section is not None else tuple(valid)
        if not isinstance(data, dict):
            raise SceneError(f"{file}: {where}: expected a table, got {show(data)}")
        self.data = data
        unknown = [k for k in data if k not in valid]
        if unknown:
            k = unknown[0]
            raise SceneError(
                f"{file}: {where}: unknown key {show(k)}{close_matches(k, valid)} "
                f"(valid keys: {', '.join(valid)})")

    def get(self, k: str, base: Path | None = None):
        """Key k read as :mod:`flesh.keys` declares it (type, range, default)."""
        d = self.decl[k]
        if d.type == "number":
            return self.number(k, d.default, lo=d.lo, hi=d.hi, lo_open=d.lo_open,
                               hi_open=d.hi_open, required=d.required)
        if d.type == "integer":
            return self.integer(k, d.default, lo=d.lo, hi=d.hi, why=d.why)
        if d.type == "boolean":
            return self.boolean(k, d.default)
        if d.type == "choice":
            return self.string(k, d.default, choices=d.choices)
        if d.type == "string":
            return self.string(k, d.default, required=d.required,
                               nonempty=d.required or d.nonempty)
        if d.type == "names":
            return self.names(k, default=d.default)
        if d.type == "pairs":
            return self.pairs(k)
        if d.type == "path":
            return self.path(k, base)
        if d.type == "paths":
            return tuple(base / x for x in self.names(k, default=d.default))
        raise KeyError(f"{self.where}.{k} is read by its own code (type {d.type!r})")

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
    t = _Table(f, "[layer]", d, (), "layer")
    kernel = t.get("kernel")
    stiffness = t.get("stiffness")
    if kernel == "wyvill" and stiffness:
        raise t.fail("stiffness", "0 (the wyvill kernel derives its stiffness)", stiffness)
    return LayerSpec(
        isovalue=t.get("isovalue"), kernel=kernel, influence=t.get("influence"),
        stiffness=stiffness, site_prefix=t.get("site_prefix"), site_group=t.get("site_group"),
        coat_geoms=t.get("coat_geoms"),
    )


def _skeleton(f, i, d, layer: LayerSpec) -> SkeletonSpec:
    where = f"[[skeleton]][{i}]"
    t = _Table(f, where, d, (), "[[skeleton]]")
    name = t.get("name")
    kind = t.get("kind")
    body = t.get("body")
    site = t.get("site")
    if (body is None) == (site is None):
        raise SceneError(f"{f}: {where}: expected exactly one of 'body' or 'site' (the frame "
                         f"the skeleton rides on), got {'both' if body else 'neither'}")
    n_min, n_max = _N_POINTS[kind]
    pts = t.points("points", n_min, n_max, required=kind != "point")
    if pts is None:
        pts = ((0.0, 0.0, 0.0),)
    radius = t.get("radius")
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
    stiffness = t.get("stiffness")
    if stiffness and layer.kernel == "wyvill":
        raise t.fail("stiffness", "0 (the wyvill kernel derives its stiffness)", stiffness)
    return SkeletonSpec(
        name=name, kind=kind, points=pts, body=body, site=site, radius=radius, radii=radii,
        smooth=t.get("smooth"), influence=t.get("influence"), stiffness=stiffness, key=where)


def _groups(f, d) -> tuple:
    if not isinstance(d, dict):
        raise SceneError(f"{f}: [groups]: expected a table of group name -> skeleton names, "
                         f"got {show(d)}")
    t = _Table(f, "[groups]", d, tuple(d))
    return tuple((g, t.names(g)) for g in d)


def _contact(f, d) -> ContactSpec:
    t = _Table(f, "[contact]", d, (), "contact")
    obstacles = t.data.get("obstacles", t.decl["obstacles"].default)
    if isinstance(obstacles, list):
        obstacles = t.names("obstacles")
    elif obstacles not in OBSTACLE_MODES:
        raise t.fail("obstacles", '"uncoated", "none" or a list of geom names', obstacles)
    return ContactSpec(
        pressure=t.get("pressure"), damping=t.get("damping"), c1=t.get("c1"),
        bulge_height=t.get("bulge_height"), bulge_peak=t.get("bulge_peak"),
        anisotropy=t.get("anisotropy"), obstacles=obstacles, resolution=t.get("resolution"),
        coarse=t.get("coarse"), friction=t.get("friction"), friction_pairs=_friction_pairs(t),
        friction_damping=t.get("friction_damping"),
        friction_stiffness=t.get("friction_stiffness"),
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
    t = _Table(f, "[volume]", d, (), "volume")
    targets = []
    for i, e in enumerate(_array_of_tables(f, "volume.target", t.data.get("target", []))):
        tt = _Table(f, f"[[volume.target]][{i}]", e, (), "[[volume.target]]")
        targets.append(VolumeTarget(tt.get("skeleton"), tt.get("track"), key=tt.where))
    return VolumeSpec(
        enabled=t.get("enabled"), alpha=t.get("alpha"), beta=t.get("beta"), rate=t.get("rate"),
        targets=tuple(targets), rays=t.get("rays"))


def _flesh_point(f, i, d) -> FleshPointSpec:
    t = _Table(f, f"[[flesh_point]][{i}]", d, (), "[[flesh_point]]")
    return FleshPointSpec(
        name=t.get("name"), parent=t.get("parent"), mass=t.get("mass"),
        frequency=t.get("frequency"), damping_ratio=t.get("damping_ratio"),
        pos=t.vector("pos", 3, t.decl["pos"].default), armature=t.get("armature"),
        gravcomp=t.get("gravcomp"), thickness=t.get("thickness"), group=t.get("group"),
        key=t.where,
    )


def _tracks(f, d, base: Path) -> TracksSpec:
    t = _Table(f, "[tracks]", d, (), "tracks")
    files = t.get("files", base)
    motion = t.get("motion", base)
    fps = t.get("fps")
    if motion is not None and motion.suffix.lower() == ".npy" and fps is None:
        raise SceneError(f"{f}: [tracks].fps: a .npy motion clip needs its frame rate, "
                         f"expected a number > 0, got nothing")
    kinematic = t.get("kinematic")
    if kinematic and motion is None:
        raise SceneError(f"{f}: [tracks].kinematic: true needs [tracks].motion")
    return TracksSpec(files=files, motion=motion, fps=fps, kinematic=kinematic,
                      interp=t.get("interp"), ends=t.get("ends"))


def _visemes(f, d, base: Path) -> VisemeSpec:
    t = _Table(f, "[visemes]", d, (), "visemes")
    cps = t.get("control_points")
    shapes = []
    if "shapes" in t.data:
        st = _Table(f, "[visemes.shapes]", t.data["shapes"], VISEME_NAMES)
        if not cps and st.data:
            raise SceneError(f"{f}: [visemes].control_points: viseme shapes need the control "
                             f"points they move, expected a list of mocap body names")
        for v in st.data:
            shapes.append((v, st.points(v, len(cps), len(cps))))
    return VisemeSpec(file=t.get("file", base), control_points=cps, shapes=tuple(shapes))


def _substance(f, d) -> SubstanceSpec | None:
    if d is None:
        return None
    t = _Table(f, "[substance]", d, (), "substance")
    rest = t.get("rest")
    cutoff = t.get("cutoff")
    if rest > 0 and cutoff > 0 and cutoff <= rest:
        raise t.fail("cutoff", f"a number > rest = {rest:g} m (or 0)", cutoff)
    return SubstanceSpec(
        groups=t.get("groups"), stiffness=t.get("stiffness"), rest=rest, cutoff=cutoff,
        friction=t.get("friction"), fusion_threshold=t.get("fusion_threshold"))


def _render(f, d, base: Path) -> RenderSpec:
    t = _Table(f, "[render]", d, (), "render")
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
    return RenderSpec(fps=t.get("fps"), skin=t.get("skin"), resolution=t.get("resolution"),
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
    blend = _Table(f, "[blend]", doc.get("blend", {}), (), "blend")
    exclude = _Table(f, "[exclude]", doc.get("exclude", {}), (), "exclude")
    sim = _Table(f, "[simulation]", doc.get("simulation", {}), (), "simulation")
    fps = tuple(_flesh_point(f, i, e) for i, e in
                enumerate(_array_of_tables(f, "flesh_point", doc.get("flesh_point", []))))
    return Spec(
        path=p, layer=layer, skeletons=skels, groups=_groups(f, doc.get("groups", {})),
        blend_auto=blend.get("auto"), blend=blend.get("pairs"), exclude=exclude.get("pairs"),
        contact=_contact(f, doc.get("contact", {})),
        volume=_volume(f, doc.get("volume", {})), flesh_points=fps,
        tracks=_tracks(f, doc.get("tracks", {}), base),
        visemes=_visemes(f, doc.get("visemes", {}), base),
        render=_render(f, doc.get("render", {}), base),
        duration=sim.get("duration"),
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
