"""Property-based tests (hypothesis) of the user-facing parsers: any input either parses to
a valid object or raises the parser's one-line error type, never another exception."""

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lmpc_jax import policy
from lmpc_jax.policy_file import PolicyFileError, load_policy, to_document, validate_document
from lmpc_jax.robots import get_robot
from lmpc_jax.terrain import MAX_SLOPE_DEG, Track, TrackSpecError, parse_track
from lmpc_jax.world.pushes import Push, PushSpecError, parse_push

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# text made of the characters the grammars use, plus look-alikes that must be refused
SPEC_CHARS = st.sampled_from(list("0123456789.:,-+eE =tfxydur \t") + ["０", "٣", "_", "n", "i"])
spec_text = st.one_of(st.text(SPEC_CHARS, max_size=40), st.text(max_size=40))


def _one_line(e):
    assert "\n" not in str(e).strip(), str(e)


@FAST
@given(spec_text)
def test_parse_track_parses_or_refuses_in_one_line(spec):
    try:
        track = parse_track(spec)
    except TrackSpecError as e:
        _one_line(e)
        return
    assert isinstance(track, Track) and len(track.segments) >= 1
    for s, L in track.segments:
        assert math.isfinite(s) and abs(s) <= MAX_SLOPE_DEG and math.isfinite(L) and L > 0
    assert isinstance(parse_track(track.spec()), Track)  # its spec parses again


number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.sampled_from(["1e999", "-0", ".5", "5.", "1_0", "０", "nan", "inf", ""]),
)


@FAST
@given(st.lists(st.tuples(number, number), min_size=0, max_size=70))
def test_parse_track_of_generated_segments(segments):
    spec = ",".join(f"{a}:{b}" for a, b in segments)
    try:
        track = parse_track(spec)
    except TrackSpecError as e:
        _one_line(e)
        return
    assert len(track.segments) == len(segments)


@FAST
@given(spec_text)
def test_parse_push_parses_or_refuses_in_one_line(spec):
    try:
        push = parse_push(spec)
    except PushSpecError as e:
        _one_line(e)
        return
    assert isinstance(push, Push)
    assert all(math.isfinite(v) for v in (push.t, push.fx, push.fy, push.dur))


@FAST
@given(
    st.dictionaries(
        st.sampled_from(["t", "fx", "fy", "dur", "fz", "T"]), number, min_size=0, max_size=5
    )
)
def test_parse_push_of_generated_fields(fields):
    spec = ",".join(f"{k}={v}" for k, v in fields.items())
    try:
        push = parse_push(spec)
    except PushSpecError as e:
        _one_line(e)
        return
    assert push.t >= 0 and 0 < push.dur <= 60


# ---- policy files: generated JSON documents -----------------------------------------------

json_values = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**40), 10**40),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=8),
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=20,
)


@pytest.fixture(scope="module")
def seed_doc():
    robot = get_robot("rabbit")
    return to_document(robot, policy.seed_params(robot), "seed")


PATHS = [
    (),
    ("format_version",),
    ("robot",),
    ("name",),
    ("meta",),
    ("policy",),
    ("policy", "M"),
    ("observation",),
    ("observation", "names"),
    ("observation", "mean"),
    ("observation", "std"),
    ("action",),
    ("action", "nominal"),
    ("action", "scale"),
    ("action", "low"),
    ("action", "high"),
    ("gait",),
    ("gait", "frequency_hz"),
    ("controller",),
    ("controller", "slope_follow"),
]


def _replace(doc, path, value):
    doc = json.loads(json.dumps(doc))
    if not path:
        return value
    where = doc
    for k in path[:-1]:
        where = where[k]
    where[path[-1]] = value
    return doc


@settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(st.sampled_from(PATHS), json_values)
def test_validate_document_of_mutated_documents(seed_doc, path, value):
    doc = _replace(seed_doc, path, value)
    try:
        pol = validate_document(doc, source="p.json")
    except PolicyFileError as e:
        _one_line(e)
        return
    for a in pol.params.values():
        assert a.dtype.kind == "f" and all(math.isfinite(x) for x in a.ravel())


@settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(st.one_of(json_values, st.text(max_size=60), st.binary(max_size=60)))
def test_load_policy_of_arbitrary_files(tmp_path_factory, content):
    path = tmp_path_factory.mktemp("h") / "p.json"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, str):
        path.write_text(content, encoding="utf-8")
    else:
        path.write_text(json.dumps(content), encoding="utf-8")
    try:
        load_policy(path)
    except PolicyFileError as e:
        _one_line(e)


# ---- randomisation specs (lmpc_jax.world.randomize) ----------------------------------------


def _factor_keys():
    from lmpc_jax.world.randomize import FACTORS

    return sorted(FACTORS)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.one_of(
        json_values,
        st.dictionaries(
            st.one_of(st.sampled_from(_factor_keys()), st.text(max_size=6)),
            st.one_of(st.lists(json_values, max_size=3), json_values),
            max_size=4,
        ),
    )
)
def test_randomize_validate_parses_or_refuses_in_one_line(spec):
    from lmpc_jax.world.randomize import RandomizeSpecError, validate

    try:
        out = validate(spec)
    except RandomizeSpecError as e:
        _one_line(e)
        return
    for low, high in out.values():
        assert math.isfinite(low) and math.isfinite(high) and low <= high


def test_randomize_validate_refuses_huge_integers_in_one_line():
    from lmpc_jax.world.randomize import RandomizeSpecError, validate

    key = _factor_keys()[0]
    with pytest.raises(RandomizeSpecError):
        validate({key: [10**400, 10**400]})
