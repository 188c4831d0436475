"""MJCF for flesh mass points: a point mass joined to a bone or a control point by a damped,
zero-rest-length spring (XML / ElementTree level; never touches ``MjData``).

Two constructions, chosen from the parent:

- **Dynamic (or static) parent body**: the point is a child body of the parent with three
  slide joints along the parent's x, y, z axes, ``ref = springref = 0``; the spring pulls it
  back to ``pos`` in the parent frame and the damping acts on the velocity relative to the
  parent.
- **Mocap parent (keyframed control point)**: a mocap body has no velocity, so slide joints
  under it follow it rigidly. The point is instead a world body with three slide joints
  along world x, y, z whose ``ref``/``springref`` are the anchor's initial world position,
  so each joint's ``qpos`` *is* the point's world coordinate. The coupling moves the spring
  rest position ``model.qpos_spring`` onto the anchor every step
  (:func:`flesh.coupling.write_anchors`). Joint damping acts on the absolute velocity; the
  coupling can add ``damping * anchor_vel`` to make it relative.

  A spatial tendon with ``springlength="0"`` between the control point and the point was
  measured and rejected: its damping acts along the tendon only, so under gravity (tendon
  vertical) a horizontal step oscillates almost undamped (peak-to-peak 14 mm after 3 s
  against 0.07 mm with slide joints, f = 5 Hz, zeta = 0.1), and its direction is undefined
  at zero length.

Spring constants (per axis): with omega = 2 pi f and the effective mass
``m_eff = mass + armature`` (MuJoCo adds joint armature to the mass-matrix diagonal of
each slide dof), ``k = m_eff omega^2`` and ``d = 2 zeta m_eff omega``. The undamped
frequency f and damping ratio zeta are then exact for a point on an immovable (mocap,
static or very heavy) parent; on a free parent of mass M the relative motion has the
reduced mass ``m M / (m + M)``. Gravity acts on ``mass`` only: the point rests
``mass * g / k`` below its anchor (``gravcomp = 1`` on the body removes the sag).

Integrator: with ``implicitfast`` (or ``implicit``) the damping is implicit and the stiffness
explicit, so a step needs roughly ``2 pi f dt < 2`` (f = 200 Hz diverged at dt = 2 ms);
frequency and damping are accurate to a few tenths of a percent for ``2 pi f dt <~ 0.06``.
``discrete`` is stable for stiff springs but adds numerical damping of about
``pi f dt`` to zeta (measured zeta x1.31 at f = 5 Hz, dt = 2 ms, zeta = 0.1).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from flesh.errors import SceneError, SpecError
from flesh.vec import rotate

__all__ = [
    "AXES",
    "FleshPoint",
    "add_flesh_points",
    "flesh_point_element",
    "spring_constants",
]

AXES = ("x", "y", "z")
"""Suffixes of the three slide joints of a flesh point: ``{name}_x``, ``{name}_y``, ``{name}_z``."""

_ORIENT_ATTRS = ("axisangle", "euler", "xyaxes", "zaxis")


@dataclass(frozen=True)
class FleshPoint:
    """A flesh mass point as generated into the MJCF.

    Attributes:
        name: Body name of the point.
        parent: Name of the body or mocap control point it hangs on.
        mocap: True if the parent is a mocap body (world slide joints, see module doc).
        pos_local: (3,) rest position in the parent frame, m.
        anchor0: (3,) initial world rest position for a mocap parent, m (the joints'
            ``ref``/``springref``); zeros for a body parent.
        mass: Point mass, kg.
        frequency: Undamped spring frequency f, Hz.
        damping_ratio: zeta, dimensionless.
        armature: Slide joint armature, kg.
        stiffness: Per-axis spring stiffness k, N/m.
        damping: Per-axis damping d, N s/m.
        joint_names: The three slide joint names (x, y, z).
        site_name: Name of the site at the point.
    """

    name: str
    parent: str
    mocap: bool
    pos_local: tuple[float, float, float]
    anchor0: tuple[float, float, float]
    mass: float
    frequency: float
    damping_ratio: float
    armature: float
    stiffness: float
    damping: float
    joint_names: tuple[str, str, str]
    site_name: str


def spring_constants(
    mass: float, frequency: float, damping_ratio: float, armature: float = 0.0
) -> tuple[float, float]:
    """Per-axis stiffness and damping for a given frequency and damping ratio.

    Args:
        mass: Point mass m, kg (> 0).
        frequency: Undamped frequency f, Hz (> 0).
        damping_ratio: zeta (>= 0).
        armature: Joint armature a, kg (>= 0); the effective mass is m + a.

    Returns:
        (k N/m, d N s/m) = ((m + a) (2 pi f)^2, 2 zeta (m + a) 2 pi f).

    Raises:
        SpecError: A parameter out of range or not finite.
    """
    for label, v, lo, strict in (("mass", mass, 0.0, True), ("frequency", frequency, 0.0, True),
                                 ("damping_ratio", damping_ratio, 0.0, False),
                                 ("armature", armature, 0.0, False)):
        ok = math.isfinite(v) and (v > lo if strict else v >= lo)
        if not ok:
            raise SpecError(f"flesh point {label} must be {'>' if strict else '>='} {lo}, "
                            f"got {v!r}")
    m_eff = mass + armature
    w = 2.0 * math.pi * frequency
    return m_eff * w * w, 2.0 * damping_ratio * m_eff * w


def _fmt(x: float) -> str:
    return repr(float(x))


def _vec(v: Iterable[float]) -> str:
    return " ".join(_fmt(x) for x in v)


def flesh_point_element(
    name: str,
    parent: str,
    pos: Iterable[float],
    mass: float,
    frequency: float,
    damping_ratio: float,
    *,
    mocap_anchor: Iterable[float] | None = None,
    armature: float = 0.0,
    radius: float = 0.01,
    gravcomp: float = 0.0,
) -> tuple[ET.Element, FleshPoint]:
    """The ``<body>`` element of one flesh point, and its record.

    Args:
        name: Body name; joints are ``{name}_x|y|z``, the site ``{name}_site``.
        parent: Parent body (or mocap control point) name, recorded only.
        pos: (3,) rest position in the parent frame, m.
        mass: Point mass, kg.
        frequency: Undamped spring frequency f, Hz.
        damping_ratio: zeta.
        mocap_anchor: (3,) initial world rest position if the parent is a mocap body; the
            element is then meant for ``<worldbody>``. None for a body parent (the element
            goes inside the parent).
        armature: Slide joint armature, kg (part of the effective mass, see module doc).
        radius: Radius, m, of the site and of the sphere giving the (irrelevant: slide
            joints only) rotational inertia.
        gravcomp: Body gravity compensation (0 = full sag ``mass g / k``, 1 = none).

    Returns:
        (element, record).

    Raises:
        SpecError: Bad parameter.
    """
    k, d = spring_constants(mass, frequency, damping_ratio, armature)
    p = np.asarray(list(pos), dtype=np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise SpecError(f"flesh point {name!r}: pos must be 3 finite numbers, got {p}")
    if not (math.isfinite(radius) and radius > 0):
        raise SpecError(f"flesh point {name!r}: radius must be > 0, got {radius!r}")
    mocap = mocap_anchor is not None
    if mocap:
        a = np.asarray(list(mocap_anchor), dtype=np.float64)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise SpecError(f"flesh point {name!r}: mocap_anchor must be 3 finite numbers, "
                            f"got {a}")
        body_pos, ref = a, a
    else:
        a = np.zeros(3)
        body_pos, ref = p, np.zeros(3)
    body = ET.Element("body", {"name": name, "pos": _vec(body_pos)})
    if gravcomp:
        body.set("gravcomp", _fmt(gravcomp))
    joint_names = tuple(f"{name}_{ax}" for ax in AXES)
    for i, jn in enumerate(joint_names):
        axis = [0.0, 0.0, 0.0]
        axis[i] = 1.0
        # class="main" and explicit values so no default class or childclass leaks in.
        ET.SubElement(body, "joint", {
            "name": jn, "class": "main", "type": "slide", "pos": "0 0 0",
            "axis": _vec(axis), "ref": _fmt(ref[i]), "springref": _fmt(ref[i]),
            "stiffness": _fmt(k), "damping": _fmt(d), "armature": _fmt(armature),
            "frictionloss": "0", "springdamper": "0 0", "limited": "false",
        })
    inertia = 0.4 * mass * radius * radius
    ET.SubElement(body, "inertial", {"pos": "0 0 0", "mass": _fmt(mass),
                                     "diaginertia": _vec([inertia] * 3)})
    site_name = f"{name}_site"
    ET.SubElement(body, "site", {"name": site_name, "class": "main", "size": _fmt(radius)})
    rec = FleshPoint(
        name=name, parent=parent, mocap=mocap, pos_local=tuple(float(x) for x in p),
        anchor0=tuple(float(x) for x in a), mass=float(mass), frequency=float(frequency),
        damping_ratio=float(damping_ratio), armature=float(armature), stiffness=k,
        damping=d, joint_names=joint_names, site_name=site_name,
    )
    return body, rec




def _parse_vec(text: str | None, n: int, default: list[float], what: str) -> np.ndarray:
    if text is None:
        return np.array(default, dtype=np.float64)
    try:
        v = np.array([float(x) for x in text.split()])
    except ValueError:
        v = np.zeros(0)
    if v.shape != (n,):
        raise SceneError(f"{what} must be {n} numbers, got {text!r}")
    return v


def add_flesh_points(
    xml: str, points: Iterable[Mapping[str, object]]
) -> tuple[str, list[FleshPoint]]:
    """Injects flesh points into an MJCF string.

    Each entry of ``points`` is a mapping of :func:`flesh_point_element` keyword arguments
    (``name``, ``parent``, ``mass``, ``frequency``, ``damping_ratio``, optional ``pos`` (default
    0), ``armature``, ``radius``, ``gravcomp``); ``mocap_anchor`` is derived from the XML. A
    mocap parent must be a direct child of ``<worldbody>``; if it is oriented by anything
    other than ``quat`` the point must sit at its origin (pos = 0). ``<include>`` files are
    not followed (pass the expanded XML).

    Args:
        xml: MJCF text.
        points: Point descriptions.

    Returns:
        (new MJCF text, records; ``[p.name for p in records]`` are the created bodies).

    Raises:
        SceneError: Unparsable XML, unknown parent, unsupported mocap parent, name clash.
        SpecError: Bad point parameters.
    """
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as e:
        raise SceneError(f"MJCF: cannot parse XML: {e}") from e
    worldbody = root.find("worldbody")
    if worldbody is None:
        raise SceneError("MJCF: no <worldbody> element")
    parent_of = {c: p for p in root.iter() for c in p}
    bodies = {b.get("name"): b for b in worldbody.iter("body") if b.get("name")}
    taken = {e.get("name") for e in root.iter() if e.get("name")}
    records = []
    for spec in points:
        kw = dict(spec)
        name, parent = kw.get("name"), kw.get("parent")
        if not isinstance(name, str) or not name:
            raise SpecError(f"flesh point needs a non-empty 'name', got {name!r}")
        for suffix in ("", *(f"_{a}" for a in AXES), "_site"):
            if name + suffix in taken:
                raise SceneError(f"flesh point {name!r}: name {name + suffix!r} already "
                                 f"exists in the MJCF")
        if parent == "world":
            el = worldbody
            is_mocap = False
        else:
            el = bodies.get(parent)
            if el is None:
                raise SceneError(f"flesh point {name!r}: parent body {parent!r} not found; "
                                 f"bodies: {sorted(bodies)}")
            is_mocap = el.get("mocap", "false").strip().lower() == "true"
        pos = np.asarray(list(kw.get("pos", (0.0, 0.0, 0.0))), dtype=np.float64)
        if is_mocap:
            if parent_of.get(el) is not worldbody:
                raise SceneError(f"flesh point {name!r}: mocap parent {parent!r} must be a "
                                 f"direct child of <worldbody>")
            bpos = _parse_vec(el.get("pos"), 3, [0, 0, 0], f"body {parent!r} pos")
            orient = [a for a in _ORIENT_ATTRS if el.get(a) is not None]
            if orient and np.any(pos != 0.0):
                raise SceneError(f"flesh point {name!r}: mocap parent {parent!r} is oriented "
                                 f"by {orient[0]!r}; use quat, or pos = 0")
            q = _parse_vec(el.get("quat"), 4, [1, 0, 0, 0], f"body {parent!r} quat")
            kw["mocap_anchor"] = bpos + rotate(q / np.linalg.norm(q), pos)
        kw["parent"] = parent
        kw["pos"] = pos
        try:
            body, rec = flesh_point_element(**kw)
        except TypeError as e:
            raise SpecError(f"flesh point {name!r}: bad parameters {sorted(kw)}: {e}") from e
        (worldbody if is_mocap else el).append(body)
        taken.update({rec.name, *rec.joint_names, rec.site_name})
        records.append(rec)
    return ET.tostring(root, encoding="unicode"), records
