"""The scene format's JSON Schema (docs/scene.schema.json, written by `nulltrack schema`) as an
editor reads it, by an independent validator (pip's `jsonschema`, draft 2020-12): every shipped
scene is valid, and what the renderer refuses (an unknown key, a key of another majorant
source, a wrong type, an unknown node kind) is invalid."""

import copy
import json
import tomllib
from pathlib import Path

import jsonschema
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCHEMA = json.loads((ROOT / "docs" / "scene.schema.json").read_text())
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)
SCENES = sorted((ROOT / "scenes").glob("*.toml")) + sorted((ROOT / "scenes" / "stress").glob("*.toml"))


def test_the_schema_is_a_valid_draft_2020_12_schema():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.name)
def test_every_shipped_scene_is_valid(path):
    errors = [e.message for e in VALIDATOR.iter_errors(tomllib.loads(path.read_text()))]
    assert not errors, errors


def edited(edit):
    scene = copy.deepcopy(tomllib.loads((ROOT / "scenes" / "plume_detail.toml").read_text()))
    edit(scene)
    return scene


@pytest.mark.parametrize(
    "what, edit",
    [
        ("an unknown key", lambda s: s["camera"].update(zoom=2.0)),
        ("a wrong type", lambda s: s["camera"].update(fov="wide")),
        ("a vector of two", lambda s: s["camera"].update(eye=[1.0, 2.0])),
        ("an unknown choice", lambda s: s["render"].update(sampler="halton")),
        (
            "a key of another source",
            lambda s: s["render"].update(majorant={"kind": "grid", "source": "bound", "eps": 0.1}),
        ),
        ("an unknown node kind", lambda s: s["density"]["nodes"].update(x={"kind": "voronoi"})),
        ("a missing required key", lambda s: s["medium"].pop("density_scale")),
    ],
)
def test_what_the_renderer_refuses_is_invalid(what, edit):
    assert not VALIDATOR.is_valid(edited(edit)), what
