"""Property-based tests: any scene document or --set string is accepted as a valid scene or
refused with one sentence (SceneError), never a traceback, a hang, or a silently ignored key."""

import math
import string

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ca_river.errors import SceneError
from ca_river.model.scene import SCHEMA, load_scene, parse_set, resolve_scene
from conftest import to_toml

FUZZ = settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])

KNOWN_KEYS = [(s, k) for s, keys in SCHEMA.items() for k in keys]
scalars = st.one_of(
    st.booleans(), st.integers(min_value=-2**70, max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.sampled_from([0, 1, 0.5, 36.5, 33.0, -1.0, 1e-300, 1e300, "bcii", "bci", "box", "default"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                       st.dictionaries(st.text(max_size=5), inner, max_size=3)),
                      max_leaves=6)
names = st.one_of(st.sampled_from([s for s, _ in KNOWN_KEYS]), st.text(string.printable + "éΦ漢", min_size=1, max_size=10))


@st.composite
def documents(draw):
    doc = {}
    for _ in range(draw(st.integers(0, 4))):
        if draw(st.booleans()):
            section, key = draw(st.sampled_from(KNOWN_KEYS))
        else:
            section, key = draw(names), draw(names)
        body = doc.setdefault(section, {}) if draw(st.integers(0, 9)) else doc
        if isinstance(body, dict):
            body[key] = draw(values)
    return doc


def _accepted_means_applied(doc, scene):
    for section, body in doc.items():
        for key, value in body.items():
            got = scene[section][key]
            if isinstance(value, float) and math.isnan(value):
                raise AssertionError("NaN accepted")
            assert got == value or (isinstance(value, int) and got == float(value)), (section, key)


def _one_sentence(err):
    msg = str(err)
    assert msg and "\n" not in msg and "Traceback" not in msg


@FUZZ
@given(documents())
def test_any_scene_document_is_accepted_or_refused_in_one_sentence(doc):
    try:
        scene = resolve_scene(doc)
    except SceneError as err:
        _one_sentence(err)
    else:
        _accepted_means_applied(doc, scene)


@FUZZ
@given(documents())
def test_any_scene_file_is_accepted_or_refused_in_one_sentence(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("fuzz") / "scene.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    try:
        load_scene(str(path))
    except SceneError as err:
        _one_sentence(err)


@FUZZ
@given(st.text(string.printable + "éΦ=", max_size=40))
def test_any_set_string_is_accepted_or_refused_in_one_sentence(text):
    try:
        name, value = parse_set(text)
        scene = resolve_scene(None, [(name, value)])
    except SceneError as err:
        _one_sentence(err)
    else:
        section, _, key = name.partition(".")
        assert scene[section][key] == value


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 60))
def test_deep_nesting_is_refused_not_crashed(tmp_path_factory, depth):
    path = tmp_path_factory.mktemp("deep") / "scene.toml"
    path.write_text("[source]\nflux_cm3_s = " + "[" * depth * 20 + "]" * depth * 20 + "\n")
    try:
        load_scene(str(path))
    except SceneError as err:
        _one_sentence(err)
