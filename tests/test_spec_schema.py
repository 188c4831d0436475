"""Each TOML key declared once (flesh.keys): the parser, the records' defaults, the README
table and the JSON Schema agree, because they are all derived from the declarations; the
schema accepts every bundled description and rejects what the parser rejects."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import jsonschema
import pytest

from flesh.contact import ContactParams, Material
from flesh.errors import SceneError
from flesh.keys import SECTIONS, json_schema, markdown_table
from flesh.spec import (
    ContactSpec,
    LayerSpec,
    RenderSpec,
    SubstanceSpec,
    TracksSpec,
    VolumeSpec,
    parse_spec,
)

ROOT = Path(__file__).resolve().parents[1]
VALIDATOR = jsonschema.Draft202012Validator(json_schema())
# sections whose keys are all optional: one key alone is a whole valid description
FLAT = [s for s in SECTIONS if not s.startswith("[[") and s != "groups"]
SCALAR = ("number", "integer", "boolean", "choice")
FLAT_KEYS = [(s, k) for s in FLAT for k, d in SECTIONS[s].items() if d.type in SCALAR]


def _doc(section, key, value):
    return {section: {key: value}}


def test_shipped_schema_and_readme_table_are_the_derived_ones():
    shipped = json.loads((ROOT / "flesh" / "flesh.schema.json").read_text())
    assert shipped == json_schema(), "run python scripts/keys_docs.py"
    jsonschema.Draft202012Validator.check_schema(shipped)
    assert markdown_table() in (ROOT / "README.md").read_text(), "run scripts/keys_docs.py"


@pytest.mark.parametrize("toml", sorted((ROOT / "models").glob("*.toml")), ids=lambda p: p.stem)
def test_every_bundled_description_validates(toml):
    doc = tomllib.loads(toml.read_text())
    errors = [e.message for e in VALIDATOR.iter_errors(doc)]
    assert not errors, errors
    parse_spec(doc, toml)  # and the parser agrees


def test_a_written_coat_description_validates():
    from flesh.scene import coat_description

    doc = tomllib.loads(coat_description(ROOT / "tests" / "data" / "dm_humanoid.xml"))
    assert not [e.message for e in VALIDATOR.iter_errors(doc)]


@pytest.mark.parametrize(("section", "key"), FLAT_KEYS, ids=lambda x: str(x))
def test_schema_and_parser_reject_a_wrong_type_and_accept_the_default(section, key):
    d = SECTIONS[section][key]
    wrong = 3.5 if d.type == "choice" else "hard"
    assert not VALIDATOR.is_valid(_doc(section, key, wrong))
    with pytest.raises(SceneError, match=key):
        parse_spec(_doc(section, key, wrong))
    if d.default is not None:
        assert VALIDATOR.is_valid(_doc(section, key, d.default))
        parse_spec(_doc(section, key, d.default))


@pytest.mark.parametrize(("section", "key"),
                         [(s, k) for s, k in FLAT_KEYS
                          if SECTIONS[s][k].lo is not None or SECTIONS[s][k].hi is not None],
                         ids=lambda x: str(x))
def test_schema_and_parser_agree_on_the_bounds(section, key):
    d = SECTIONS[section][key]
    step = 1 if d.type == "integer" else 1e-6
    cases = []
    if d.lo is not None:
        cases += [(d.lo if d.lo_open else d.lo - step, False), (d.lo + step, True)]
    if d.hi is not None:
        cases += [(d.hi if d.hi_open else d.hi + step, False), (d.hi - step, True)]
    for v, ok in cases:
        v = int(v) if d.type == "integer" else float(v)
        assert VALIDATOR.is_valid(_doc(section, key, v)) == ok, (v, ok)
        if ok:
            parse_spec(_doc(section, key, v))
        else:
            with pytest.raises(SceneError, match=key):
                parse_spec(_doc(section, key, v))


def test_unknown_keys_are_rejected_by_both():
    assert not VALIDATOR.is_valid({"contact": {"presure": 1e5}})
    with pytest.raises(SceneError, match="presure"):
        parse_spec({"contact": {"presure": 1e5}})


@pytest.mark.parametrize(("record", "section"), [
    (LayerSpec, "layer"), (ContactSpec, "contact"), (VolumeSpec, "volume"),
    (TracksSpec, "tracks"), (SubstanceSpec, "substance"), (RenderSpec, "render")])
def test_record_defaults_are_the_declared_ones(record, section):
    rec = record()
    for f in dataclasses.fields(record):
        if f.name in SECTIONS[section]:
            assert getattr(rec, f.name) == SECTIONS[section][f.name].default, f.name


def test_api_contact_defaults_are_the_declared_ones():
    """One contact pressure default, whichever object a user builds (was 1e5 vs 1e4)."""
    c = SECTIONS["contact"]
    m, p = Material(), ContactParams()
    assert m.pressure == c["pressure"].default == parse_spec({}).contact.pressure
    for k in ("damping", "friction", "friction_damping", "friction_stiffness"):
        assert getattr(m, k) == c[k].default, k
    assert (p.resolution, p.coarse) == (c["resolution"].default, c["coarse"].default)


@pytest.mark.parametrize(("mesh", "ok"), [
    ("body.obj", True), ({"torso": "a.obj", "head": "b.glb"}, True), ("", False), ({}, False),
    ({"torso": ""}, False), (["body.obj"], False), (3, False)], ids=str)
def test_schema_and_parser_agree_on_render_mesh(mesh, ok):
    """``[render].mesh``, a structured key read by its own code: a file or a table part =
    file, the same values accepted by both."""
    doc = _doc("render", "mesh", mesh)
    assert VALIDATOR.is_valid(doc) == ok
    if ok:
        spec = parse_spec(doc, ROOT / "models" / "x.toml")
        assert [p for _, p in spec.render.mesh] == [
            ROOT / "models" / f for f in ([mesh] if isinstance(mesh, str) else mesh.values())]
    else:
        with pytest.raises(SceneError, match="mesh"):
            parse_spec(doc)
