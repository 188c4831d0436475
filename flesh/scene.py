"""Loading a scene: an MJCF plus the layer description beside it (``scene.xml`` +
``scene.toml``, schema in :mod:`flesh.spec`), every name resolved once.

:func:`load_scene` reads the MJCF, reads the TOML if present (else *auto-coats* the geoms),
injects the flesh points (:mod:`flesh.fleshpoints`), compiles the model, builds the
skeletons, the blending graph and the :class:`~flesh.field.Layer`, edits MuJoCo's collision
filters, and loads the tracks. Everything that can be wrong with a scene is reported here
as a :class:`~flesh.errors.SceneError` naming the file and the key (or MuJoCo's own message
with its line), never later in the step loop.

Skeletons from sites and geoms (local coordinates are in the frame of the site's or geom's
*body*; one layer frame per skeleton-carrying body):

* sphere -> point, thickness ``size[0]``;
* capsule, cylinder -> segment along the local z axis, half-length ``size[1]``, radius
  ``size[0]`` (a cylinder gets round caps);
* ellipsoid, box -> segment along the longest axis with radius ``r`` = mean of the other two
  half-sizes, ends at ``+-(a - r)``; a point of thickness mean(half-sizes) when
  ``a - r < ROUND_TOL * r`` (nearly round);
* plane, hfield, mesh: not coated. A mesh geom stays MuJoCo's: it is an obstacle if its body
  carries no skeleton, coated (collisions off) if it does.

Auto-coat (no TOML, or ``[layer].coat_geoms = true``): every collidable (contype or
conaffinity non-zero) primitive geom of a non-world body becomes a skeleton named like the
geom (``{body}_geom{id}`` if unnamed), one group per body, blend along the body tree.
:func:`coat_description` writes that description as explicit TOML.

Collisions (the default, and the only mode): a geom is *coated* when its body carries
skeletons (world body, planes and hfields excepted). MuJoCo's collisions coated-vs-coated
and coated-vs-obstacle are switched off, so the layer is their contact model. Obstacles are
by default every collidable uncoated geom (floor, props): flesh handles their contacts with
the layer, MuJoCo keeps obstacle-vs-obstacle. ``[contact].obstacles = "none"`` or a list of
geoms keeps the other uncoated geoms MuJoCo's, colliding with coated geoms as before (a
spare contype/conaffinity bit does this: coated geoms get ``contype = 0, conaffinity = bit``,
MuJoCo-kept geoms and flexes gain ``bit`` in contype). Explicit ``<pair>`` elements between
a coated geom and another group's coated geom or an obstacle make a flesh pair (with their
friction) and MuJoCo's copy is switched off (``PAIR_OFF_MARGIN``); a pair flesh does not make
(with a MuJoCo-kept geom, or inside one blended group) stays MuJoCo's.
MuJoCo's ``<exclude>`` and contype/conaffinity decide which flesh pairs collide
(:class:`_CollisionRules`).

Blending default: groups = one per body (a body's skeletons sum); groups of a body and of
its nearest skeleton-carrying ancestor blend (a flesh point's ancestor is its parent);
every other pair of groups collides, e.g. a hand and the torso.
"""

from __future__ import annotations

import difflib
import importlib.resources
import logging
import math
import os
import tempfile
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import mujoco
import numpy as np

from flesh.blending import build_graph
from flesh.coupling import resolve_channels, set_collision_filters, set_pair_margins
from flesh.errors import SceneError, SpecError
from flesh.field import Layer
from flesh.fleshpoints import FleshPoint, add_flesh_points
from flesh.kernels import make_kernel
from flesh.skeletons import make_skeleton
from flesh.spec import (
    ContactSpec,
    RenderSpec,
    Spec,
    SubstanceSpec,
    VolumeSpec,
    default_spec,
    load_spec,
    read_utf8,
    show,
)
from flesh.tracks import MotionClip, Track, VisemeTrack, load_track_file, track_file_kind
from flesh.vec import rotate

__all__ = ["Scene", "bundled_scenes", "coat_description", "load_scene", "scene_files",
           "with_track_files"]

log = logging.getLogger(__name__)

ROUND_TOL = 0.1  # an ellipsoid/box whose long half-axis exceeds r by < 10% of r is a point
SNAP_REL = 1e-12  # auto-coat: a skeleton coordinate within this fraction of its thickness of
# 0 is round-off of the geom's rotation (1e-17 m on a 0.07 m capsule) and is 0; `flesh coat`
# then writes 0, and the description it writes gives the same layer to the last bit

_G = mujoco.mjtGeom
_UNCOATABLE = (int(_G.mjGEOM_PLANE), int(_G.mjGEOM_HFIELD))
_NOT_OBSTACLES = (int(_G.mjGEOM_SDF),)  # left to MuJoCo (one warning)
_PRIMITIVES = (int(_G.mjGEOM_SPHERE), int(_G.mjGEOM_CAPSULE), int(_G.mjGEOM_CYLINDER),
               int(_G.mjGEOM_ELLIPSOID), int(_G.mjGEOM_BOX))
_QPOS_SIZE = {int(mujoco.mjtJoint.mjJNT_FREE): 7, int(mujoco.mjtJoint.mjJNT_BALL): 4,
              int(mujoco.mjtJoint.mjJNT_SLIDE): 1, int(mujoco.mjtJoint.mjJNT_HINGE): 1}


@dataclass(frozen=True)
class Scene:
    """A loaded scene: the compiled model, the layer on it and everything the loop needs.

    Attributes:
        name: the MJCF's stem.
        xml_path: the MJCF file, or None (a model given in memory).
        toml_path: the layer description, or None (auto-coated).
        spec: the parsed description (:func:`flesh.spec.default_spec` when auto-coated).
        model: ``mujoco.MjModel`` with the flesh points injected and the collision filters
            edited (see the module docstring).
        layer: the implicit layer; skeleton ``i`` rides frame ``layer.skeletons[i].frame``.
        frame_body: (F,) int64 MuJoCo body id of each layer frame (set the frames from
            ``data.xpos[frame_body]``, ``data.xmat[frame_body]``).
        coated_geoms: (n,) int64 geoms inside the flesh (MuJoCo contacts off).
        obstacle_geoms: (n,) int64 uncoated geoms whose contacts with the layer flesh
            handles.
        flesh_points: records of the injected flesh points.
        contact: ``[contact]`` parameters.
        volume: ``[volume]`` parameters.
        volume_targets: (skeleton index, track channel) pairs scaling rest volumes.
        tracks: channel name -> Track from ``[tracks].files``.
        visemes: the viseme track, or None.
        viseme_shapes: viseme name -> (P, 3) control point offsets, m.
        control_mocap_id: (P,) int64 mocap index of each viseme control point.
        motion: the motion clip, or None; its columns are the qpos of the MJCF *without*
            flesh points: ``data.qpos[base_qpos_adr] = motion.sample(t)``.
        base_qpos_adr: (nq0,) int64 address in ``model`` qpos of each qpos entry of the
            MJCF without flesh points.
        kinematic: the motion clip drives qpos.
        render: ``[render]`` parameters.
        duration: s.
        substance: ``[substance]`` parameters (section 6), or None (no soft substance);
            its groups are checked against the layer's groups.
        skeleton_friction: (n_skeletons, 2) ``[mu, priority]`` of each skeleton: MuJoCo's
            ``friction[0]`` and ``priority`` of the geom it coats (a site or explicit
            skeleton: of its body's coated geoms, the highest priority and largest mu;
            none: MuJoCo's default 1, 0).
        pair_friction: ``{frozenset({name, name}): mu}`` from ``[contact].friction_pairs``
            and the MJCF's ``<pair>`` elements (group and obstacle geom names).
        contact_exclude: ``frozenset({name, name})`` pairs of groups or of a group and an
            obstacle geom that MuJoCo's rules say do not collide (``<exclude>``,
            contype/conaffinity): flesh makes no patch between them.
    """

    name: str
    xml_path: Path | None
    toml_path: Path | None
    spec: Spec
    model: mujoco.MjModel
    layer: Layer
    frame_body: np.ndarray
    coated_geoms: np.ndarray
    obstacle_geoms: np.ndarray
    flesh_points: tuple[FleshPoint, ...]
    contact: ContactSpec
    volume: VolumeSpec
    volume_targets: tuple[tuple[int, str], ...]
    tracks: Mapping[str, Track]
    visemes: VisemeTrack | None
    viseme_shapes: Mapping[str, np.ndarray]
    control_mocap_id: np.ndarray
    motion: MotionClip | None
    base_qpos_adr: np.ndarray
    kinematic: bool
    render: RenderSpec
    duration: float
    substance: SubstanceSpec | None = None
    meta: dict = field(default_factory=dict, compare=False)
    skeleton_friction: np.ndarray | None = None
    pair_friction: dict = field(default_factory=dict, compare=False)
    contact_exclude: frozenset = frozenset()


# ============================================================================ bundled scenes
def _models_dir():
    try:
        return importlib.resources.files("flesh.models")
    except ModuleNotFoundError:  # a source tree that is not installed
        return Path(__file__).resolve().parent.parent / "models"


def bundled_scenes() -> dict[str, Path]:
    """Scene name -> MJCF path of the scenes shipped in ``flesh.models``."""
    out = {}
    for entry in _models_dir().iterdir():
        if entry.name.endswith(".xml"):
            out[entry.name[:-4]] = Path(str(entry))
    return dict(sorted(out.items()))


DEFAULT_SCENE = "character"  # what `flesh run` runs with no SCENE


def scene_description(path) -> str:
    """The first sentence of the MJCF's leading comment (for ``flesh scenes``)."""
    text = Path(path).read_text()
    start = text.find("<!--")
    if start < 0 or start > text.find("<mujoco"):
        return ""
    body = " ".join(text[start + 4:text.find("-->", start)].split())
    return body.split(". ")[0].rstrip(".") + "."


def _resolve_path(path) -> tuple[Path, Path | None]:
    """The MJCF and its TOML (None when there is none) for a path or a bundled scene name.

    An existing file wins; a bare name that is not a file (nothing there, or a folder such
    as the one ``--export ball`` leaves) is a bundled scene name.
    """
    p = Path(path)
    if p.is_file() and p.suffix == "" and len(p.parts) == 1 and p.name in bundled_scenes():
        log.warning("%s: loading the file of that name here (%s), not the bundled scene "
                    "of that name (run from another folder for it)", path, p.resolve())
    if not p.is_file() and p.suffix == "" and len(p.parts) == 1:
        scenes = bundled_scenes()
        if p.name in scenes:
            p = scenes[p.name]
        else:
            raise SceneError(f"{path}: no such file or bundled scene; bundled scenes: "
                             f"{', '.join(scenes) or '(none)'}{_close(p.name, scenes)}")
    if p.suffix.lower() == ".toml":
        p = p.with_suffix(".xml")
    if not p.is_file():
        what = "is a directory, not" if p.is_dir() else "no such"
        raise SceneError(f"{p}: {what} MJCF file")
    t = p.with_suffix(".toml")
    if os.path.lexists(t) and not t.is_file():  # never auto-coat in place of a broken TOML
        what = "a directory" if t.is_dir() else "a broken link"
        raise SceneError(f"{t}: expected the scene's layer description file, got {what}")
    return p, (t if t.is_file() else None)


def _close(name, candidates) -> str:
    m = difflib.get_close_matches(str(name), [str(c) for c in candidates], n=3, cutoff=0.5)
    return f"; close matches: {', '.join(repr(x) for x in m)}" if m else ""


# ============================================================================ MJCF
def _compile_file(path: Path) -> mujoco.MjModel:
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as e:
        raise SceneError(f"{path}: MuJoCo cannot load the MJCF: {str(e).strip()}") from e


def _compile_text(xml: str, path: Path) -> mujoco.MjModel:
    """Compile modified MJCF text so that relative paths resolve as for ``path``."""
    try:
        if "<include" in xml:  # includes resolve at parse time: compile from a sibling file
            fd, tmp = tempfile.mkstemp(suffix=".xml", prefix=f".{path.stem}.flesh-",
                                       dir=path.parent)
            try:
                with os.fdopen(fd, "w", encoding="utf-8") as fh:
                    fh.write(xml)
                return mujoco.MjModel.from_xml_path(tmp)
            finally:
                os.unlink(tmp)
        spec = mujoco.MjSpec.from_string(xml)
        spec.modelfiledir = str(path.parent) + os.sep
        return spec.compile()
    except ValueError as e:
        raise SceneError(f"{path}: MuJoCo cannot compile the MJCF with flesh points: "
                         f"{str(e).strip()}") from e


def _name(model, obj, i) -> str:
    return mujoco.mj_id2name(model, obj, int(i)) or ""


def _names(model, obj, n) -> list[str]:
    return [x for x in (_name(model, obj, i) for i in range(n)) if x]


def _lookup(model, obj, what: str, name: str, label: str, key: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        n = {mujoco.mjtObj.mjOBJ_BODY: model.nbody, mujoco.mjtObj.mjOBJ_SITE: model.nsite,
             mujoco.mjtObj.mjOBJ_GEOM: model.ngeom}[obj]
        raise SceneError(f"{label}: {key}: unknown {what} {show(name)}"
                         f"{_close(name, _names(model, obj, n))}")
    return int(i)


def _rotate(q, v) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return rotate(q / np.linalg.norm(q), np.asarray(v, dtype=float))


def shape_skeleton(gtype: int, size, pos, quat):
    """A site's or geom's shape as a skeleton in its body frame (module docstring).

    Returns:
        (kind, (n, 3) points in the body frame, thickness e in m), or None if not coatable.
    """
    size = np.asarray(size, dtype=float)
    pos = np.asarray(pos, dtype=float)
    if gtype == _G.mjGEOM_SPHERE:
        return "point", pos.reshape(1, 3), float(size[0])
    if gtype in (_G.mjGEOM_CAPSULE, _G.mjGEOM_CYLINDER):
        r, half = float(size[0]), float(size[1])
        if half <= 0.0:
            return "point", pos.reshape(1, 3), r
        ax = _rotate(quat, [0.0, 0.0, half])
        return "segment", np.stack([pos - ax, pos + ax]), r
    if gtype in (_G.mjGEOM_ELLIPSOID, _G.mjGEOM_BOX):
        a = int(np.argmax(size[:3]))
        r = float(np.mean(np.delete(size[:3], a)))
        half = float(size[a]) - r
        if half < ROUND_TOL * r:
            return "point", pos.reshape(1, 3), float(np.mean(size[:3]))
        d = np.zeros(3)
        d[a] = half
        ax = _rotate(quat, d)
        return "segment", np.stack([pos - ax, pos + ax]), r
    return None


@dataclass
class _Raw:
    """A skeleton before the layer is built."""

    name: str
    kind: str
    body: int
    points: np.ndarray
    radii: np.ndarray | None
    e: float
    key: str
    smooth: bool = False
    influence: float | None = None
    stiffness: float | None = None
    group: str | None = None
    tree_parent: int | None = None  # blend-tree parent body for flesh points
    group_key: str | None = None  # the TOML key that named ``group`` explicitly
    geom: int = -1  # the geom an auto-coated skeleton coats


def _collect(model, spec: Spec, label: str, fps: tuple[FleshPoint, ...]) -> list[_Raw]:
    raws: list[_Raw] = []
    lay = spec.layer
    # sites selected by prefix or group
    for s in range(model.nsite):
        nm = _name(model, mujoco.mjtObj.mjOBJ_SITE, s)
        by_prefix = bool(lay.site_prefix) and nm.startswith(lay.site_prefix)
        by_group = lay.site_group >= 0 and int(model.site_group[s]) == lay.site_group
        if not (by_prefix or by_group):
            continue
        sk = shape_skeleton(int(model.site_type[s]), model.site_size[s], model.site_pos[s],
                            model.site_quat[s])
        key = f"site {show(nm or f'#{s}')}"
        if sk is None:
            raise SceneError(f"{label}: {key}: selected as a skeleton by [layer] but its type "
                             f"cannot be coated")
        kind, pts, e = sk
        raws.append(_Raw(nm or f"site{s}", kind, int(model.site_bodyid[s]), pts, None, e, key))
    # explicit skeletons
    for sp in spec.skeletons:
        pts = np.array(sp.points, dtype=float)
        if sp.site is not None:
            s = _lookup(model, mujoco.mjtObj.mjOBJ_SITE, "site", sp.site, label, f"{sp.key}.site")
            pts = model.site_pos[s] + np.array([_rotate(model.site_quat[s], p) for p in pts])
            body = int(model.site_bodyid[s])
        else:
            body = _lookup(model, mujoco.mjtObj.mjOBJ_BODY, "body", sp.body, label,
                           f"{sp.key}.body")
        radii = None if sp.radii is None else np.array(sp.radii)
        e = sp.radius if sp.radius is not None else float(np.max(radii))
        raws.append(_Raw(sp.name, sp.kind, body, pts, radii, e, sp.key, sp.smooth,
                         sp.influence, sp.stiffness))
    # auto-coat
    if lay.coat_geoms:
        for g in range(model.ngeom):
            b = int(model.geom_bodyid[g])
            collidable = model.geom_contype[g] or model.geom_conaffinity[g]
            if b == 0 or not collidable or int(model.geom_type[g]) not in _PRIMITIVES:
                continue
            kind, pts, e = shape_skeleton(int(model.geom_type[g]), model.geom_size[g],
                                          model.geom_pos[g], model.geom_quat[g])
            pts = np.where(np.abs(pts) <= SNAP_REL * e, 0.0, pts)
            nm = _name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
            nm = nm or f"{_name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f'body{b}'}_geom{g}"
            raws.append(_Raw(nm, kind, b, pts, None, e, f"geom {show(nm)}", geom=g))
    # flesh point skeletons
    for fp, sp in zip(fps, spec.flesh_points, strict=True):
        if sp.thickness > 0:
            b = _lookup(model, mujoco.mjtObj.mjOBJ_BODY, "body", fp.name, label, sp.key)
            parent = _lookup(model, mujoco.mjtObj.mjOBJ_BODY, "body", fp.parent, label,
                             f"{sp.key}.parent")
            raws.append(_Raw(fp.name, "point", b, np.zeros((1, 3)), None, sp.thickness,
                             sp.key, group=sp.group or _body_group(model, parent),
                             tree_parent=parent,
                             group_key=f"{sp.key}.group" if sp.group else None))
    seen: dict[str, str] = {}
    for r in raws:
        if r.name in seen:
            raise SceneError(f"{label}: {r.key}: skeleton name {show(r.name)} is already used "
                             f"by {seen[r.name]}")
        seen[r.name] = r.key
    if not raws:
        raise SceneError(f"{label}: no skeletons: expected sites named "
                         f"{show(lay.site_prefix + '...')}, [[skeleton]] entries, "
                         f"[[flesh_point]] thickness or [layer].coat_geoms = true")
    return raws


def _body_group(model, b: int) -> str:
    return _name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body{b}"


def _build_layer(model, spec: Spec, label: str, raws: list[_Raw]):
    carriers = sorted({r.body for r in raws})
    frame_of = {b: i for i, b in enumerate(carriers)}
    lay = spec.layer
    skels = []
    for r in raws:
        infl = r.influence if r.influence is not None else lay.influence
        k = r.stiffness if r.stiffness is not None else lay.stiffness
        try:
            kern = make_kernel(lay.kernel, c=lay.isovalue, e=r.e, R=infl * r.e, k=k or None,
                               name=f"skeleton {r.name!r}")
            skels.append(make_skeleton(r.name, r.kind, r.points, kern, radii=r.radii,
                                       frame=frame_of[r.body], smooth=r.smooth, body=r.body))
        except SpecError as e:
            raise SceneError(f"{label}: {r.key}: {e}") from e
    names = [r.name for r in raws]
    # groups
    groups: dict[str, list[str]] = {}
    listed: dict[str, str] = {}
    for g, members in spec.groups:
        for m in members:
            if m not in names:
                raise SceneError(f"{label}: [groups].{g}: unknown skeleton {show(m)}"
                                 f"{_close(m, names)}")
            if m in listed:
                raise SceneError(f"{label}: [groups].{g}: skeleton {show(m)} is already in "
                                 f"group {show(listed[m])}")
            listed[m] = g
        groups[g] = list(members)
    named = Counter(r.group for r in raws if r.group_key is not None and r.name not in listed)
    known = set(groups) | {r.group or _body_group(model, r.body) for r in raws
                           if r.group_key is None and r.name not in listed}
    known |= {g for g, n in named.items() if n >= 2}  # a group made of flesh points
    for r in raws:  # a group named explicitly must exist: a typo must not make a new group
        if r.group_key is not None and r.name not in listed and r.group not in known:
            raise SceneError(f"{label}: {r.group_key}: unknown group {show(r.group)}"
                             f"{_close(r.group, known)} (groups: {', '.join(sorted(known))}; "
                             f"a group of one flesh point is declared in [groups])")
    for r in raws:
        if r.name not in listed:
            g = r.group or _body_group(model, r.body)
            groups.setdefault(g, []).append(r.name)
            listed[r.name] = g
    # blend along the body tree
    body_groups: dict[int, set[str]] = {}
    tree_parent: dict[int, int] = {}
    for r in raws:
        body_groups.setdefault(r.body, set()).add(listed[r.name])
        if r.tree_parent is not None:
            tree_parent[r.body] = r.tree_parent
    blend: set[tuple[str, str]] = set()
    if spec.blend_auto:
        for b in carriers:
            p = tree_parent.get(b, int(model.body_parentid[b]))
            while p != 0 and p not in body_groups:
                p = tree_parent.get(p, int(model.body_parentid[p]))
            if p == 0 or b == 0:
                continue
            for ga in body_groups[p]:
                for gb in body_groups[b]:
                    if ga != gb:
                        blend.add(tuple(sorted((ga, gb))))
    gnames = list(groups)
    for label_key, pairs in (("[blend].pairs", spec.blend), ("[exclude].pairs", spec.exclude)):
        for a, b in pairs:
            for x in (a, b):
                if x not in groups:
                    raise SceneError(f"{label}: {label_key}: unknown group {show(x)}"
                                     f"{_close(x, gnames)} (groups: {', '.join(gnames)})")
    blend.update(tuple(sorted(p)) for p in spec.blend)
    try:
        graph = build_graph(names, groups, sorted(blend), spec.exclude)
        layer = Layer(skels, graph, n_frames=len(carriers))
    except SpecError as e:
        raise SceneError(f"{label}: {e}") from e
    return layer, np.array(carriers, dtype=np.int64)


def _collisions(model, spec: Spec, label: str, carriers: np.ndarray):
    """Decide coated and obstacle geoms and edit the model's collision filters."""
    carrier = np.zeros(model.nbody, dtype=bool)
    carrier[carriers] = True
    carrier[0] = False
    gtype = model.geom_type
    coated = carrier[model.geom_bodyid] & ~np.isin(gtype, _UNCOATABLE)
    collidable = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    obs = spec.contact.obstacles
    obstacle = np.zeros(model.ngeom, dtype=bool)
    unmodelled = ~coated & collidable & np.isin(gtype, _NOT_OBSTACLES)
    if unmodelled.any():
        names = [_name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom #{g}"
                 for g in np.nonzero(unmodelled)[0]]
        log.warning("%s: geoms %s have a type flesh does not model as an obstacle; their "
                    "contacts with the flesh stay MuJoCo's", label, ", ".join(names))
    if obs == "uncoated":
        obstacle = ~coated & collidable & ~unmodelled
    elif obs != "none":
        for i, nm in enumerate(obs):
            g = _lookup(model, mujoco.mjtObj.mjOBJ_GEOM, "geom", nm, label,
                        f"[contact].obstacles[{i}]")
            if coated[g]:
                raise SceneError(f"{label}: [contact].obstacles[{i}]: geom {show(nm)} is "
                                 f"coated by flesh (its body carries skeletons); expected an "
                                 f"uncoated geom")
            obstacle[g] = True
    kept = ~coated & ~obstacle & collidable
    flex = model.nflex > 0  # flex bodies are not modelled: their contacts stay MuJoCo's
    used = int(np.bitwise_or.reduce(np.concatenate(
        [model.geom_contype, model.geom_conaffinity, model.flex_contype,
         model.flex_conaffinity, [0]]).astype(np.int64)))
    free = [b for b in range(32) if not used >> b & 1]
    need = (kept.any() or flex) and coated.any()
    bit = (1 << free[0]) if (free and need) else 0
    if need and not bit:
        log.warning("%s: no spare contype bit: MuJoCo-kept geoms and flexes no longer "
                    "collide with coated geoms", label)
    set_collision_filters(model, coated, kept, bit)
    return (np.nonzero(coated)[0].astype(np.int64), np.nonzero(obstacle)[0].astype(np.int64))


def _keyed(label: str, key: str, load, *args, **kwargs):
    """``load(*args, **kwargs)``; its SceneError names the TOML file and key first."""
    try:
        return load(*args, **kwargs)
    except SceneError as e:
        raise SceneError(f"{label}: {key}: {e}") from e


def _check_clip_quaternions(model, motion, where: str) -> None:
    """A free or ball joint's quaternion in every clip frame must have a length (a zero
    quaternion is no rotation at all, and normalising it gives NaN)."""
    for j in range(model.njnt):
        t = int(model.jnt_type[j])
        if t not in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL):
            continue
        a = int(model.jnt_qposadr[j]) + (3 if t == mujoco.mjtJoint.mjJNT_FREE else 0)
        norm = np.linalg.norm(motion.track.values[:, a:a + 4], axis=1)
        bad = np.nonzero(~(norm > 1e-9))[0]
        if bad.size:
            raise SceneError(f"{where}: frame {int(bad[0])}: the quaternion of joint "
                             f"{show(_name(model, mujoco.mjtObj.mjOBJ_JOINT, j))} (columns "
                             f"{a}..{a + 3}) must have a non-zero length, got "
                             f"{motion.track.values[bad[0], a:a + 4].tolist()}")


def _base_qpos_adr(model, fps: tuple[FleshPoint, ...]) -> np.ndarray:
    flesh = {j for p in fps for j in p.joint_names}
    adr = []
    for j in range(model.njnt):
        if _name(model, mujoco.mjtObj.mjOBJ_JOINT, j) in flesh:
            continue
        a = int(model.jnt_qposadr[j])
        adr.extend(range(a, a + _QPOS_SIZE[int(model.jnt_type[j])]))
    return np.array(adr, dtype=np.int64)


# ============================================================================ entry points
def load_scene(path, *, spec: Spec | None = None) -> Scene:
    """Load an MJCF (``.xml``, its ``.toml`` or a bundled scene name) and its layer, or put
    a layer on a model the caller already holds.

    Args:
        path: MJCF path, the TOML beside it, a name from :func:`bundled_scenes`, a
            ``mujoco.MjModel`` (used as is: flesh edits its collision filters in place) or a
            ``mujoco.MjSpec`` (compiled; the scene's ``model`` is the compiled model).
        spec: use this description instead of the TOML file (None: the TOML beside the
            MJCF, or the auto-coat default when there is none or the model is given).

    Raises:
        SceneError: naming the file and the key (or MuJoCo's message with its line).
    """
    if isinstance(path, mujoco.MjSpec | mujoco.MjModel):
        return _load_model(path, spec)
    if not isinstance(path, str | os.PathLike):
        raise SceneError(f"load_scene: expected an MJCF path, a bundled scene name, a "
                         f"mujoco.MjModel or a mujoco.MjSpec, got {type(path).__name__}")
    xml_path, toml_path = _resolve_path(path)
    if spec is None:
        spec = load_spec(toml_path) if toml_path is not None else default_spec()
    else:
        toml_path = spec.path
    label = str(toml_path) if toml_path is not None else str(xml_path)
    read_utf8(xml_path, "MJCF")  # MuJoCo's parse error would not say why
    model0 = _compile_file(xml_path)  # MuJoCo's own messages for a malformed file
    fps: tuple[FleshPoint, ...] = ()
    model = model0
    if spec.flesh_points:
        xml = read_utf8(xml_path, "MJCF")
        try:
            xml, recs = add_flesh_points(xml, [p.as_kwargs() for p in spec.flesh_points])
        except (SceneError, SpecError) as e:
            raise SceneError(f"{label}: [[flesh_point]]: {e}") from e
        fps = tuple(recs)
        model = _compile_text(xml, xml_path)
    return _build_scene(xml_path.stem, xml_path, toml_path, spec, label, model0, model, fps)


def _load_model(model, spec: Spec | None) -> Scene:
    """:func:`load_scene` of an in-memory ``MjModel`` or ``MjSpec``."""
    if isinstance(model, mujoco.MjSpec):
        try:
            model = model.compile()
        except ValueError as e:
            raise SceneError(f"MjSpec: MuJoCo cannot compile it: {str(e).strip()}") from e
    spec = default_spec() if spec is None else spec
    name = bytes(model.names).split(b"\0", 1)[0].decode() or "model"  # <mujoco model=...>
    toml_path = spec.path
    label = str(toml_path) if toml_path is not None else f"model {name!r}"
    if spec.flesh_points:
        raise SceneError(f"{label}: [[flesh_point]] adds bodies and joints to the MJCF; give "
                         "the MJCF path to load_scene, or add them to your model yourself")
    return _build_scene(name, None, toml_path, spec, label, model, model, ())


def _build_scene(name, xml_path, toml_path, spec, label, model0, model, fps) -> Scene:
    """The layer, collisions, tracks and contact of a compiled model (``model0``: the MJCF
    without flesh points, for the motion clip's columns)."""
    raws = _collect(model, spec, label, fps)
    layer, frame_body = _build_layer(model, spec, label, raws)
    rules = _CollisionRules(model)  # MuJoCo's filters as written, before flesh edits them
    coated, obstacles = _collisions(model, spec, label, frame_body)
    base_adr = _base_qpos_adr(model, fps)
    # tracks
    tr = spec.tracks
    tracks: dict[str, Track] = {}
    for f in tr.files:
        loaded = _keyed(label, "[tracks].files", load_track_file, f, interp=tr.interp,
                        ends=tr.ends)
        resolve_channels(model, loaded, f"{label}: [tracks].files: {f}")  # name the file
        for ch, t in loaded.items():
            if ch in tracks:
                raise SceneError(f"{label}: [tracks].files: channel {show(ch)} of {f} is "
                                 f"already defined by an earlier file")
            tracks[ch] = t
    motion = None
    if tr.motion is not None:
        motion = _keyed(label, "[tracks].motion", MotionClip.load, tr.motion, fps=tr.fps,
                        interp=tr.interp, ends=tr.ends)
        if motion.nq != model0.nq:
            raise SceneError(f"{label}: [tracks].motion: {tr.motion} has {motion.nq} qpos "
                             f"columns, expected the MJCF's nq = {model0.nq}")
        _check_clip_quaternions(model0, motion, f"{label}: [tracks].motion: {tr.motion}")
    targets = []
    for t in spec.volume.targets:
        if t.skeleton not in layer.names:
            raise SceneError(f"{label}: {t.key}.skeleton: unknown skeleton {show(t.skeleton)}"
                             f"{_close(t.skeleton, layer.names)}")
        if t.track not in tracks:
            raise SceneError(f"{label}: {t.key}.track: unknown track channel {show(t.track)}"
                             f"{_close(t.track, tracks)} (channels: {', '.join(tracks)})")
        targets.append((layer.names.index(t.skeleton), t.track))
    vs = spec.visemes
    visemes = (_keyed(label, "[visemes].file", VisemeTrack.load, vs.file)
               if vs.file is not None else None)
    mocap = []
    for i, cp in enumerate(vs.control_points):
        b = _lookup(model, mujoco.mjtObj.mjOBJ_BODY, "body", cp, label,
                    f"[visemes].control_points[{i}]")
        if model.body_mocapid[b] < 0:
            raise SceneError(f"{label}: [visemes].control_points[{i}]: body {show(cp)} is not "
                             f"a mocap body; expected a body with mocap=\"true\"")
        mocap.append(int(model.body_mocapid[b]))
    shapes = {v: np.array(o, dtype=float).reshape(-1, 3) for v, o in vs.shapes}
    sub = spec.substance
    if sub is not None:
        gnames = list(layer.graph.group_names)
        for i, gname in enumerate(sub.groups):
            if gname not in gnames:
                raise SceneError(f"{label}: [substance].groups[{i}]: unknown group "
                                 f"{show(gname)}{_close(gname, gnames)} (groups: "
                                 f"{', '.join(gnames[:12])}{'...' if len(gnames) > 12 else ''})")
    contact = spec.contact if toml_path is not None else autocoat_contact(model, layer)
    _check_contact_stability(model, layer, contact, label)
    skel_mu = _skeleton_friction(model, raws, layer, coated)
    pair_mu = _pair_friction(model, spec, label, layer, obstacles)
    excluded, mj_pairs, owned_pairs = rules.flesh_pairs(layer, coated, obstacles)
    for k, mu in mj_pairs.items():
        pair_mu.setdefault(k, mu)
    _disown_pairs(model, owned_pairs)
    return Scene(
        name=name, xml_path=xml_path, toml_path=toml_path, spec=spec, model=model,
        layer=layer, frame_body=frame_body, coated_geoms=coated, obstacle_geoms=obstacles,
        flesh_points=fps, contact=contact, volume=spec.volume,
        volume_targets=tuple(targets), tracks=tracks, visemes=visemes, viseme_shapes=shapes,
        control_mocap_id=np.array(mocap, dtype=np.int64), motion=motion,
        base_qpos_adr=base_adr, kinematic=tr.kinematic, render=spec.render,
        duration=spec.duration, substance=sub, skeleton_friction=skel_mu,
        pair_friction=pair_mu, contact_exclude=frozenset(excluded),
    )



def scene_files(path) -> tuple[Path, Path | None]:
    """The MJCF and the TOML beside it (None: auto-coat) that :func:`load_scene` reads for
    ``path`` (an MJCF, its TOML or a bundled scene name).

    Raises:
        SceneError: no such file or bundled scene.
    """
    return _resolve_path(path)


def with_track_files(scene: Scene, files, source: str = "--track") -> Scene:
    """``scene`` with extra track files (what ``flesh run --track`` and a batch clip add).

    A viseme track (recognised by its structure, :func:`flesh.tracks.track_file_kind`)
    replaces the scene's; any other file's channels are added to the scene's tracks,
    replacing channels of the same name, after their names are resolved against the model
    (errors name the file).

    Args:
        files: track file paths (CSV/JSON channels, or a viseme JSON).
        source: how messages name the files' origin.

    Raises:
        SceneError: a missing file, a malformed track file, a viseme track for a scene with
            no ``[visemes]`` shapes.
    """
    files = list(files)
    if not files:
        return scene
    tracks = dict(scene.tracks)
    visemes = scene.visemes
    for f in files:
        p = Path(f)
        if not p.is_file():
            raise SceneError(f"{source} {f}: no such file")
        if track_file_kind(p) == "visemes":
            visemes = VisemeTrack.load(p)
            if not scene.viseme_shapes:
                raise SceneError(f"{source} {f}: a viseme track needs [visemes] shapes in the "
                                 f"scene {scene.name!r}, which has none")
        else:
            loaded = load_track_file(p)
            resolve_channels(scene.model, loaded, f"{source} {f}")  # errors name the file
            tracks.update(loaded)
    return replace(scene, tracks=tracks, visemes=visemes)


class _CollisionRules:
    """MuJoCo's collision rules of the MJCF as written (read before flesh edits the filters):
    ``<contact><exclude>`` body pairs, ``contype``/``conaffinity`` and explicit ``<pair>``.
    """

    def __init__(self, model):
        self.contype = model.geom_contype.astype(np.int64).copy()
        self.conaff = model.geom_conaffinity.astype(np.int64).copy()
        self.body = model.geom_bodyid.astype(np.int64).copy()
        sig = model.exclude_signature.astype(np.int64)
        self.exclude = {frozenset((int(x >> 16), int(x & 0xFFFF))) for x in sig}
        self.pairs = {frozenset((int(a), int(b))): float(f)
                      for a, b, f in zip(model.pair_geom1, model.pair_geom2,
                                         model.pair_friction[:, 0], strict=True)}
        self.pair_ids = {frozenset((int(a), int(b))): i
                         for i, (a, b) in enumerate(zip(model.pair_geom1, model.pair_geom2,
                                                        strict=True))}
        self.model = model

    def geoms_collide(self, g1: int, g2: int) -> bool:
        """MuJoCo's test for two geoms: an explicit pair, else the masks and the exclusions."""
        if frozenset((g1, g2)) in self.pairs:
            return True
        if frozenset((int(self.body[g1]), int(self.body[g2]))) in self.exclude:
            return False
        return bool(self.contype[g1] & self.conaff[g2] or self.contype[g2] & self.conaff[g1])

    def flesh_pairs(self, layer, coated: np.ndarray, obstacles: np.ndarray):
        """(excluded name pairs, {name pair: mu} of explicit pairs, indices of the explicit
        ``<pair>`` elements flesh makes) for the layer's contact pairs (groups that do not
        blend) and every group against every obstacle geom.

        A group stands for the collidable coated geoms of its skeletons' bodies; a pair of
        sides collides when any of their geom pairs would collide in MuJoCo. A side with no
        collidable geom (site or flesh point skeletons, an obstacle listed by name that is a
        visual geom) follows the body rule only: its bodies' excluded pairs."""
        m = self.model
        g = layer.graph
        bodies = [sorted({layer.skeletons[i].body for i in grp}) for grp in g.groups]
        cg = np.asarray(coated, dtype=np.int64)
        paired = np.isin(cg, np.concatenate([m.pair_geom1, m.pair_geom2]))
        # visual geoms say nothing, unless a <pair> names them
        cg = cg[(self.contype[cg] != 0) | (self.conaff[cg] != 0) | paired]
        geoms = [cg[np.isin(self.body[cg], b)].tolist() for b in bodies]
        onames = [_name(m, mujoco.mjtObj.mjOBJ_GEOM, o) or f"geom{o}" for o in obstacles]
        excluded, mus, owned = set(), {}, set()

        def decide(name_a, ga, ba, name_b, gb, bb):
            key = frozenset((name_a, name_b))
            for x in ga:
                for y in gb:
                    mu = self.pairs.get(frozenset((x, y)))
                    if mu is not None:
                        mus[key] = max(mu, mus.get(key, 0.0))
                        owned.add(self.pair_ids[frozenset((x, y))])
            if ga and gb:
                ok = any(self.geoms_collide(x, y) for x in ga for y in gb)
            else:
                ok = any(frozenset((x, y)) not in self.exclude for x in ba for y in bb)
            if not ok:
                excluded.add(key)

        for a, b in g.contact_pairs():
            decide(g.group_names[a], geoms[a], bodies[a], g.group_names[b], geoms[b], bodies[b])
        for a in range(g.n_groups):
            for o, on in zip(obstacles, onames, strict=True):
                # an obstacle listed by name may be a visual geom (no bits): body rule only
                go = [int(o)] if self.contype[o] or self.conaff[o] or np.isin(
                    o, np.concatenate([m.pair_geom1, m.pair_geom2])) else []
                decide(g.group_names[a], geoms[a], bodies[a], on, go, [int(self.body[o])])
        return excluded, mus, np.array(sorted(owned), dtype=np.int64)


PAIR_OFF_MARGIN = -1e10  # m: a <pair>'s margin so negative that MuJoCo's bounding test and
# every narrow phase reject it (the compiled model has no switch; dim 0 breaks mj_makeConstraint)


def _disown_pairs(model, owned: np.ndarray) -> None:
    """Switch off MuJoCo's copy of the explicit pairs flesh makes, so each is handled once."""
    set_pair_margins(model, owned, PAIR_OFF_MARGIN)


MUJOCO_DEFAULT_MU = 1.0  # MuJoCo's default geom friction[0]


def _skeleton_friction(model, raws: list[_Raw], layer, coated: np.ndarray) -> np.ndarray:
    """(n_skeletons, 2) [mu, priority] per layer skeleton (Scene.skeleton_friction)."""
    by_name = {r.name: r for r in raws}
    cg = np.asarray(coated, dtype=np.int64)
    out = np.empty((layer.n_skeletons, 2))
    for i, name in enumerate(layer.names):
        r = by_name[name]
        geoms = [r.geom] if r.geom >= 0 else cg[model.geom_bodyid[cg] == r.body].tolist()
        if not geoms:
            out[i] = (MUJOCO_DEFAULT_MU, 0)
            continue
        pr = model.geom_priority[geoms]
        top = pr.max()
        out[i] = (float(model.geom_friction[geoms, 0][pr == top].max()), float(top))
    return out


def _pair_friction(model, spec: Spec, label: str, layer, obstacles: np.ndarray) -> dict:
    """``[contact].friction_pairs`` checked against the group and obstacle names."""
    groups = list(layer.graph.group_names)
    obst = [_name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}" for g in obstacles]
    valid = groups + obst
    out = {}
    for i, (a, b, mu) in enumerate(spec.contact.friction_pairs):
        for x in (a, b):
            if x not in valid:
                raise SceneError(f"{label}: [contact].friction_pairs[{i}]: unknown group or "
                                 f"obstacle {show(x)}{_close(x, valid)}")
        out[frozenset((a, b))] = mu
    return out


AUTOCOAT_DEPTH = 0.1  # auto-coat: the model's weight on one contact sinks 10 % of a thickness
AUTOCOAT_ZETA = 0.5  # auto-coat: damping ratio of that contact
STABILITY_MARGIN = 100.0  # refuse contact beyond 100x the estimated explicit stability limit:
# an order-of-magnitude estimate (the bundled lips run stably at 12x it, their contacts being
# shallower than the estimate's); 1e12 Pa on the ball, the absurd run reported, is 6e4x it
AUTOCOAT_OMEGA_DT = 0.3  # auto-coat: contact frequency x timestep, well inside the explicit
# stability limit (the reaction goes through xfrc_applied, which MuJoCo integrates explicitly)
AUTOCOAT_FRICTION_BETA = 0.5  # auto-coat: friction removes half the slip per step; with the
# anchor at omega h = AUTOCOAT_OMEGA_DT it stays stable for effective masses up to 3.6x off
# (flesh.friction.stable_gains, docs/friction.md)


def autocoat_contact(model, layer) -> ContactSpec:
    """Contact pressure and damping for an auto-coated model, scaled to it.

    A point-like contact of a skeleton of thickness e and stiffness k pressed by delta gives
    ``F ~ P k pi e delta^2`` (area ``2 pi e delta`` at mean depth ``k delta / 2``, section 3.1's
    ``(f - c)``), so its stiffness is ``K = 2 P k pi e delta``. P is chosen so the whole weight
    M g rests at ``delta = AUTOCOAT_DEPTH e`` (median e and k), but no stiffer than what the
    timestep integrates stably for a typical coated body of mass m (``sqrt(K / m) dt <=
    AUTOCOAT_OMEGA_DT``). The damping D gives that contact the ratio ``AUTOCOAT_ZETA``.
    """
    m, per_stiffness, area = _contact_scales(model, layer)
    mass = float(np.sum(model.body_mass))
    g = float(np.linalg.norm(model.opt.gravity)) or 9.81
    dt = float(model.opt.timestep)
    e = float(np.median(layer.e))
    k = float(np.median(layer.k))
    delta = AUTOCOAT_DEPTH * e
    P = min(mass * g / (k * np.pi * e * delta**2),
            (AUTOCOAT_OMEGA_DT / dt) ** 2 * (m or 1.0) / per_stiffness)
    D = 2.0 * AUTOCOAT_ZETA * np.sqrt(P * per_stiffness * (m or 1.0)) / area
    return replace(ContactSpec(), pressure=float(P), damping=float(D),
                   friction_damping=AUTOCOAT_FRICTION_BETA,
                   friction_stiffness=AUTOCOAT_OMEGA_DT**2)


def _contact_scales(model, layer) -> tuple[float, float, float]:
    """(m, K / P, A): the median mass of the dynamic coated bodies (kg, 0 when none), and
    the stiffness per unit pressure (N/m per Pa) and the area (m^2) of a point-like
    contact sunk ``AUTOCOAT_DEPTH`` of a thickness (:func:`autocoat_contact`)."""
    carriers = np.unique([s.body for s in layer.skeletons if s.body > 0])
    masses = model.body_mass[carriers] if carriers.size else np.zeros(0)
    masses = masses[masses > 0]
    m = float(np.median(masses)) if masses.size else 0.0
    e = float(np.median(layer.e))
    k = float(np.median(layer.k))
    delta = AUTOCOAT_DEPTH * e
    return m, 2.0 * k * np.pi * e * delta, 2.0 * np.pi * e * delta


def contact_stability_limits(model, layer) -> tuple[float, float]:
    """Largest pressure (Pa per field unit) and damping (Pa s/m) a timestep integrates.

    The reaction goes through ``xfrc_applied``, which MuJoCo integrates explicitly: a contact
    of stiffness K and damping C on a mass m is stable for ``sqrt(K / m) dt < 2`` and
    ``C dt / m < 2``, with the contact of :func:`autocoat_contact` (``K = P K/P``,
    ``C = D A``). That contact is an estimate within an order of magnitude: the returned
    limits are ``STABILITY_MARGIN`` times its limits. ``inf`` when no coated body is dynamic.
    """
    m, per_stiffness, area = _contact_scales(model, layer)
    if m <= 0:
        return math.inf, math.inf
    dt = float(model.opt.timestep)
    return (STABILITY_MARGIN * (2.0 / dt) ** 2 * m / per_stiffness,
            STABILITY_MARGIN * 2.0 * m / (area * dt))


def _check_contact_stability(model, layer, contact: ContactSpec, label: str) -> None:
    p_max, d_max = contact_stability_limits(model, layer)
    for key, v, lim, unit in (("pressure", contact.pressure, p_max, "Pa"),
                              ("damping", contact.damping, d_max, "Pa s/m")):
        if v > lim:
            raise SceneError(f"{label}: [contact].{key}: expected at most {lim:.3g} {unit} (the "
                             f"explicit-integration stability limit of timestep "
                             f"{float(model.opt.timestep):g} s for coated bodies of "
                             f"{_contact_scales(model, layer)[0]:.3g} kg), got {v:g}")


def _toml_str(s: str) -> str:
    return show(str(s))


def _toml_num(x: float) -> str:
    return repr(float(x) + 0.0)  # the shortest text that reads back to the same float; no -0


def _toml_pts(a) -> str:
    return "[" + ", ".join("[" + ", ".join(_toml_num(v) for v in p) + "]" for p in a) + "]"


def coat_description(model_path) -> str:
    """The auto-coat description of an MJCF (any TOML beside it ignored) as TOML text.

    Every skeleton is written as an explicit ``[[skeleton]]`` on its body, with the groups
    and blend pairs spelt out (``[blend].auto = false``), so that loading the text beside
    the MJCF gives the same layer and graph. Edit it to taste.

    Raises:
        SceneError: as :func:`load_scene`; a skeleton-carrying body without a name.
    """
    xml_path, _ = _resolve_path(model_path)
    sc = load_scene(xml_path, spec=default_spec())
    m, lay, spec = sc.model, sc.layer, sc.spec.layer
    out = [f"# layer description of {xml_path.name}, written by flesh coat", "",
           "[layer]", f"isovalue = {_toml_num(spec.isovalue)}",
           f"kernel = {_toml_str(spec.kernel)}", f"influence = {_toml_num(spec.influence)}",
           f"stiffness = {_toml_num(spec.stiffness)}",
           'site_prefix = ""   # the skeletons below are explicit', "coat_geoms = false", ""]
    for s in lay.skeletons:
        bname = _name(m, mujoco.mjtObj.mjOBJ_BODY, s.body)
        if not bname:
            raise SceneError(f"{xml_path}: body #{s.body} carries skeleton {s.name!r} but has "
                             f"no name; name it in the MJCF")
        out += ["[[skeleton]]", f"name = {_toml_str(s.name)}", f"kind = {_toml_str(s.kind)}",
                f"body = {_toml_str(bname)}", f"points = {_toml_pts(s.points_local)}"]
        if np.all(s.radii == s.kernel.e):
            out.append(f"radius = {_toml_num(s.kernel.e)}")
        else:
            out.append("radii = [" + ", ".join(_toml_num(r) for r in s.radii) + "]")
        if s.smooth:
            out.append("smooth = true")
        out.append("")
    g = lay.graph
    out.append("[groups]")
    for name, ids in zip(g.group_names, g.groups, strict=True):
        out.append(f"{_toml_str(name)} = [" + ", ".join(_toml_str(lay.names[i]) for i in ids)
                   + "]")
    a, b = np.nonzero(np.triu(g.adjacency, k=1))
    pairs = ", ".join(f"[{_toml_str(g.group_names[i])}, {_toml_str(g.group_names[j])}]"
                      for i, j in zip(a, b, strict=True))
    out += ["", "[blend]", "auto = false", f"pairs = [{pairs}]", ""]
    out += _contact_toml(sc.contact)
    return "\n".join(out)


def _contact_toml(cs: ContactSpec) -> list[str]:
    """``[contact]`` with every key of ``cs`` (auto-coat scales pressure and damping to the
    model: without them the file would fall back to the fixed defaults)."""
    out = ["[contact]   # auto-coat: pressure and damping scaled to the model's weight and "
           "timestep"]
    for f in fields(ContactSpec):
        v = getattr(cs, f.name)
        if v is None or v == ():
            continue  # friction None: MuJoCo's rule on the geoms; no friction pairs
        if isinstance(v, bool):
            text = "true" if v else "false"
        elif isinstance(v, int):
            text = str(v)
        elif isinstance(v, float):
            text = _toml_num(v)
        elif isinstance(v, str):
            text = _toml_str(v)
        elif f.name == "friction_pairs":
            text = "[" + ", ".join(f"[{_toml_str(a)}, {_toml_str(b)}, {_toml_num(mu)}]"
                                   for a, b, mu in v) + "]"
        else:  # obstacles given by name
            text = "[" + ", ".join(_toml_str(x) for x in v) + "]"
        out.append(f"{f.name} = {text}")
    out.append("")
    return out
