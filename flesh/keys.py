"""Every key of the layer description (the TOML beside an MJCF), declared once: type, range,
default and meaning.

From these declarations come the parser's checks and defaults (:mod:`flesh.spec`), the
defaults of the records the API uses (:class:`flesh.spec.ContactSpec`,
:class:`flesh.contact.Material`), the README's format table (:func:`markdown_table`) and the
JSON Schema editors complete with (:func:`json_schema`, shipped as ``flesh.schema.json``).
Pure data: no MuJoCo, no flesh module.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Key", "SECTIONS", "json_schema", "markdown_table"]

KERNEL_FAMILIES = ("poly", "wyvill")
SKELETON_KINDS = ("point", "segment", "curve", "triangle")
OBSTACLE_MODES = ("uncoated", "none")
VOLUME_RATES = ("render", "physics")
SKINS = ("marching_cubes", "tracked")
INTERPS = ("linear", "smooth")
ENDS = ("clamp", "loop")
VISEME_NAMES = ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "I", "O",
                "U")  # same set as flesh.tracks.VISEMES (not imported: this stays light)
MIN_RESOLUTION = 8  # coarser marching-cubes grids cannot resolve a sphere
# upper bounds of the size-like parameters: what a 2-core machine with a few GB holds
MAX_RESOLUTION = 512  # skin grid (resolution + pad)^3 float64 samples: about 1.1 GB at 512
MAX_CONTACT_RESOLUTION = 64  # contact sampling: 64^3 = 262k points (about 25 MB) per box
MAX_COARSE = 32  # coarse detection grid per axis
MAX_DURATION = 86_400.0  # s: one simulated day (frames and steps stay far from int overflow)
MIN_FPS = 1.0  # a slower render rate makes one frame seconds of physics with no output
MAX_FPS = 10_000.0  # also bounded by the physics rate 1/timestep (flesh.sim)
MAX_RAYS = 10_000  # rays per skeleton: (n, rays) float64 per march, about 80 kB each

_NAME = {"type": "string", "minLength": 1}
_POINT = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
_PAIR = {"type": "array", "items": _NAME, "minItems": 2, "maxItems": 2}


@dataclass(frozen=True)
class Key:
    """One TOML key.

    Attributes:
        type: ``number``, ``integer``, ``boolean``, ``string``, ``choice`` (one of
            ``choices``), ``names`` (a list of non-empty strings), ``path``, ``paths``,
            ``pairs`` (``[[name, name], ...]``) or ``custom`` (checked by its own code in
            :mod:`flesh.spec`; ``schema`` says its shape).
        default: the value when absent (None: none; ``required`` keys have none).
        doc: one line: meaning and unit.
        lo, hi: bounds of a number or integer; ``lo_open``/``hi_open`` exclude them.
        why: what an integer's upper bound protects (said in the error).
        nonempty: a string that may not be "" (required strings never may).
        schema: the JSON Schema of a ``custom`` key (or one that overrides the derived one).
    """

    type: str
    default: object
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()
    required: bool = False
    why: str = ""
    schema: dict | None = None
    nonempty: bool = False

    def json(self) -> dict:
        """This key's JSON Schema (with its default and description)."""
        if self.schema is not None:
            s = dict(self.schema)
        elif self.type in ("number", "integer"):
            s = {"type": self.type}
            if self.lo is not None:
                s["exclusiveMinimum" if self.lo_open else "minimum"] = self.lo
            if self.hi is not None:
                s["exclusiveMaximum" if self.hi_open else "maximum"] = self.hi
        elif self.type == "boolean":
            s = {"type": "boolean"}
        elif self.type == "choice":
            s = {"enum": list(self.choices)}
        elif self.type in ("string", "path"):
            s = dict(_NAME) if self.required or self.nonempty or self.type == "path" \
                else {"type": "string"}
        elif self.type in ("names", "paths"):
            s = {"type": "array", "items": _NAME}
        elif self.type == "pairs":
            s = {"type": "array", "items": _PAIR}
        else:
            raise ValueError(f"custom key without a schema: {self}")
        s["description"] = self.doc
        if self.default is not None and self.default != ():
            s["default"] = list(self.default) if isinstance(self.default, tuple) else \
                self.default
        return s


def _num(default, doc, lo=None, hi=None, lo_open=False, hi_open=False, **kw) -> Key:
    return Key("number", default, doc, lo, hi, lo_open, hi_open, **kw)


def _int(default, doc, lo=None, hi=None, why="", **kw) -> Key:
    return Key("integer", default, doc, lo, hi, why=why, **kw)


def _choice(default, doc, choices) -> Key:
    return Key("choice", default, doc, choices=choices)


def _bool(default, doc) -> Key:
    return Key("boolean", default, doc)


# section -> key -> declaration; "[[name]]" sections are arrays of tables
SECTIONS: dict[str, dict[str, Key]] = {
    "layer": {
        "isovalue": _num(0.5, "c, the isovalue of the surface (section 2.1)", lo=0.0,
                         lo_open=True),
        "kernel": _choice("poly", "falloff function family F(r)", KERNEL_FAMILIES),
        "influence": _num(2.0, "R = influence * thickness: the support radius", lo=1.0,
                          lo_open=True),
        "stiffness": _num(0.0, "k = -F'(e), field units/m; poly only; 0 = 2c/(R - e)", lo=0.0),
        "site_prefix": Key("string", "flesh_", "sites whose name starts with it become "
                           "skeletons (\"\" = none)"),
        "site_group": _int(-1, "sites in this MJCF group become skeletons (-1 = none)", lo=-1),
        "coat_geoms": _bool(False, "also coat every collidable primitive geom (auto-coat; "
                            "true when the MJCF has no TOML)"),
    },
    "[[skeleton]]": {
        "name": Key("string", None, "unique skeleton name", required=True),
        "kind": _choice("point", "point 1, segment 2, curve >= 2, triangle 3 points",
                        SKELETON_KINDS),
        "body": Key("string", None, "the body it rides (exactly one of body, site)",
                    nonempty=True),
        "site": Key("string", None, "the site it rides (points in the site frame)",
                    nonempty=True),
        "points": Key("custom", None, "(n, 3) points in the frame, m",
                      schema={"type": "array", "items": _POINT, "minItems": 1}),
        "radius": _num(None, "thickness e, m (exactly one of radius, radii)", lo=0.0,
                       lo_open=True),
        "radii": Key("custom", None, "one thickness per point, m (tapered segment/curve)",
                     schema={"type": "array", "items": {"type": "number",
                                                        "exclusiveMinimum": 0}}),
        "smooth": _bool(False, "curve: Catmull-Rom through the points"),
        "influence": _num(None, "per-skeleton [layer].influence", lo=1.0, lo_open=True),
        "stiffness": _num(None, "per-skeleton [layer].stiffness", lo=0.0),
    },
    "groups": {},  # group name -> skeleton names (free keys)
    "blend": {
        "auto": _bool(True, "blend groups along the body tree"),
        "pairs": Key("pairs", (), "extra blending group pairs"),
    },
    "exclude": {
        "pairs": Key("pairs", (), "group pairs that neither blend nor collide"),
    },
    "contact": {
        "pressure": _num(1.0e5, "P, Pa per field unit: reaction pressure = P (f - c) "
                         "(section 3.1)", lo=0.0, lo_open=True),
        "damping": _num(0.0, "D, Pa s/m: extra pressure per m/s of approach speed", lo=0.0),
        "c1": _num(0.5, "propagation limit c1 as a fraction of c (c0 when anisotropic)",
                   lo=0.0, hi=1.0, hi_open=True),
        "bulge_height": _num(0.0, "h: height of the dilation b(f2), field units (0 = middle of "
                             "the admissible range)", lo=0.0),
        "bulge_peak": _num(0.5, "m as a fraction of the way from c1 to c", lo=0.0, hi=1.0,
                           lo_open=True, hi_open=True),
        "anisotropy": _bool(False, "section 3.3: c1 varies with the relative velocity"),
        "obstacles": Key("custom", "uncoated", "\"uncoated\" | \"none\" | geom names: rigid "
                         "obstacles flesh handles",
                         schema={"anyOf": [{"enum": list(OBSTACLE_MODES)},
                                           {"type": "array", "items": _NAME}]}),
        "resolution": _int(16, "contact sampling: about resolution^3 points per contact box",
                           lo=4, hi=MAX_CONTACT_RESOLUTION,
                           why=" (about resolution^3 sample points per contact)"),
        "coarse": _int(8, "points per axis of the coarse detection grid", lo=2, hi=MAX_COARSE),
        "friction": _num(None, "Coulomb mu of every contact (default: MuJoCo's rule on the "
                         "geoms' friction and priority)", lo=0.0),
        "friction_pairs": Key("custom", (), "[name, name, mu]: mu of named pairs (groups, "
                              "obstacle geoms)",
                              schema={"type": "array", "items": {
                                  "type": "array", "minItems": 3, "maxItems": 3,
                                  "prefixItems": [_NAME, _NAME, {"type": "number",
                                                                 "minimum": 0}]}}),
        "friction_damping": _num(0.5, "beta: slip velocity removed per step (flesh.friction)",
                                 lo=0.0, hi=2.0, hi_open=True),
        "friction_stiffness": _num(0.09, "gamma = (omega h)^2 of the static-friction anchor",
                                   lo=0.0, hi=1.0),
    },
    "volume": {
        "enabled": _bool(False, "PD control of the local volumes (section 4.2)"),
        "alpha": _num(1.0, "m/s per unit relative volume error", lo=0.0),
        "beta": _num(0.0, "m per unit relative volume error rate", lo=0.0),
        "rate": _choice("render", "how often volumes are measured", VOLUME_RATES),
        "rays": _int(100, "rays per skeleton for the local volumes (section 4.1)", lo=8,
                     hi=MAX_RAYS),
        "target": Key("custom", (), "[[volume.target]]: a track scales a rest volume",
                      schema={"type": "array", "items": {"$ref": "#/$defs/volume_target"}}),
    },
    "[[volume.target]]": {
        "skeleton": Key("string", None, "the skeleton whose rest volume is scaled",
                        required=True),
        "track": Key("string", None, "the track channel giving the scale", required=True),
    },
    "[[flesh_point]]": {
        "name": Key("string", None, "the body, joints {name}_x|y|z and site {name}_site",
                    required=True),
        "parent": Key("string", None, "body, or mocap control point", required=True),
        "pos": Key("custom", (0.0, 0.0, 0.0), "rest position in the parent frame, m",
                   schema=_POINT),
        "mass": _num(None, "kg", lo=0.0, lo_open=True, required=True),
        "frequency": _num(None, "Hz of the spring", lo=0.0, lo_open=True, required=True),
        "damping_ratio": _num(None, "of the spring", lo=0.0, required=True),
        "armature": _num(0.0, "kg", lo=0.0),
        "gravcomp": _num(0.0, "1 = no sag under gravity", lo=0.0, hi=1.0),
        "thickness": _num(0.0, "a point skeleton of this thickness rides it, m (0 = none)",
                          lo=0.0),
        "group": Key("string", None, "its skeleton's group (default: the parent's)",
                     nonempty=True),
    },
    "tracks": {
        "files": Key("paths", (), "track files (.csv / .json), relative to the TOML"),
        "motion": Key("path", None, "a qpos motion clip (.npy / .csv) of the MJCF"),
        "fps": _num(None, "of the motion clip (required for .npy)", lo=0.0, lo_open=True,
                    hi=1e6),
        "kinematic": _bool(False, "the clip drives qpos (the base is keyframed)"),
        "interp": _choice("linear", "interpolation between keys", INTERPS),
        "ends": _choice("clamp", "before the first and after the last key", ENDS),
    },
    "visemes": {
        "file": Key("path", None, "a viseme track (section 5.2)"),
        "control_points": Key("names", (), "mocap body names, P of them"),
        "shapes": Key("custom", None, "viseme name -> (P, 3) control point offsets, m",
                      schema={"type": "object", "additionalProperties": False,
                              "properties": {v: {"type": "array", "items": _POINT}
                                             for v in VISEME_NAMES}}),
    },
    "substance": {
        "groups": Key("names", (), "layer groups made of particles ([] = every group)"),
        "stiffness": _num(100.0, "k, N/m: pair spring", lo=0.0, lo_open=True),
        "rest": _num(0.0, "r0, m: pair rest distance (0 = median neighbour distance)", lo=0.0),
        "cutoff": _num(0.0, "rc, m: no interaction beyond (0 = 1.35 r0; must exceed r0)",
                       lo=0.0),
        "friction": _num(0.1, "mu, N s/m: pairwise relative-velocity damping", lo=0.0),
        "fusion_threshold": _num(0.0, "N: contact force above which two components merge",
                                 lo=0.0),
    },
    "render": {
        "fps": _num(60.0, "frames per second", lo=MIN_FPS, hi=MAX_FPS),
        "skin": _choice("marching_cubes", "skin kind", SKINS),
        "resolution": _int(64, "marching cubes cells along the longest axis", lo=MIN_RESOLUTION,
                           hi=MAX_RESOLUTION, why=" (about 1 GB of samples at the maximum)"),
        "color": Key("custom", None, "skin RGB or RGBA in [0, 1]",
                     schema={"type": "array", "minItems": 3, "maxItems": 4,
                             "items": {"type": "number", "minimum": 0, "maximum": 1}}),
        "camera": Key("custom", None, "[[eye], [look-at]] of the viewer, m",
                      schema={"type": "array", "items": _POINT, "minItems": 2,
                              "maxItems": 2}),
        "mesh": Key("custom", (), "an artist mesh worn over the layer (OBJ/GLB/PLY, rest "
                    "pose, world frame, m; relative to the TOML), or a table part = file",
                    schema={"anyOf": [_NAME, {"type": "object", "minProperties": 1,
                                              "additionalProperties": _NAME}]}),
    },
    "simulation": {
        "duration": _num(4.0, "simulated seconds of flesh run", lo=0.0, lo_open=True,
                         hi=MAX_DURATION),
    },
}


def default(section: str, key: str):
    """The declared default of a key (what the records' fields default to)."""
    return SECTIONS[section][key].default


def _object(keys: dict[str, Key]) -> dict:
    req = [k for k, d in keys.items() if d.required]
    out = {"type": "object", "additionalProperties": False,
           "properties": {k: d.json() for k, d in keys.items()}}
    if req:
        out["required"] = req
    return out


def json_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a layer description, from :data:`SECTIONS`."""
    props = {}
    for sec, keys in SECTIONS.items():
        if sec.startswith("[["):
            if sec == "[[volume.target]]":
                continue  # inside [volume] (a $def)
            props[sec[2:-2]] = {"type": "array", "items": _object(keys)}
        elif sec == "groups":
            props[sec] = {"type": "object", "description": "group name -> skeleton names",
                          "additionalProperties": {"type": "array", "items": _NAME}}
        else:
            props[sec] = _object(keys)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://github.com/flesh/flesh/flesh.schema.json",
        "title": "flesh layer description",
        "description": "The TOML beside an MJCF (scene.xml + scene.toml): see flesh.keys.",
        "type": "object", "additionalProperties": False, "properties": props,
        "$defs": {"volume_target": _object(SECTIONS["[[volume.target]]"])},
    }


def _range(d: Key) -> str:
    if d.type == "choice":
        return " \\| ".join(f'`"{c}"`' for c in d.choices)
    if d.type not in ("number", "integer"):
        return ""
    lo = "" if d.lo is None else f"{'>' if d.lo_open else '>='} {d.lo:g}"
    hi = "" if d.hi is None else f"{'<' if d.hi_open else '<='} {d.hi:g}"
    return ", ".join(x for x in (lo, hi) if x)


def _show(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "`true`" if v else "`false`"
    if isinstance(v, str):
        return f'`"{v}"`'
    if isinstance(v, tuple):
        return "`[" + ", ".join(_show(x).strip("`") for x in v) + "]`"
    return f"`{v:g}`" if isinstance(v, float) else f"`{v}`"


def markdown_table() -> str:
    """The README's table of every key: section, key, type, range, default, meaning."""
    rows = ["| key | type | range | default | meaning |", "|---|---|---|---|---|"]
    for sec, keys in SECTIONS.items():
        head = sec if sec.startswith("[[") else f"[{sec}]"
        if not keys:
            rows.append(f"| `{head}` name | names | | | group name -> skeleton names |")
        for k, d in keys.items():
            kind = d.type if d.type != "custom" else "see meaning"
            req = " (required)" if d.required else ""
            doc = d.doc.replace("|", "\\|")
            rows.append(f"| `{head}.{k}` | {kind}{req} | {_range(d)} | {_show(d.default)} | "
                        f"{doc} |")
    return "\n".join(rows)
