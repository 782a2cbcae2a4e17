"""Mission and campaign files mutated the way a person or a fuzzer gets them wrong, built from
the real files in ``missions/``: every key of each set to every TOML type (string, integer,
float including nan and ±inf, boolean, offset and local date-times, dates, times, arrays,
inline tables, arrays of tables), deleted, renamed, or an array-of-tables entry duplicated;
and whole files truncated, or with bytes of another encoding spliced in.

Every input is refused with :class:`MissionError` (campaigns: ``CampaignError``) naming a key
in brackets or the file's problem — or it is a valid mission.  Nothing else may escape the
loader: a ``TypeError`` from ``kind = []`` is a bug (issue #31).

Hypothesis drives the choice of file, key path, mutation and value: ~22 000 examples in all,
plus one exhaustive pass that puts each TOML type at every key path of every shipped mission.
"""

from __future__ import annotations

import datetime as dt
import math
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.mission.mission import MissionError, load_mission, parse_mission
from autopilot.output.campaign.spec import CampaignError, parse_campaign

REPO = Path(__file__).resolve().parent.parent
MISSIONS = sorted((REPO / "missions").glob("*.toml"))
CAMPAIGNS = sorted((REPO / "missions" / "campaigns").glob("*.toml"))
_DOCS = {p: tomllib.loads(p.read_text(encoding="utf-8")) for p in [*MISSIONS, *CAMPAIGNS]}

Path_ = tuple[str | int, ...]


def paths_of(doc: Any, prefix: Path_ = ()) -> Iterator[Path_]:
    """Every key path in a document: table keys and array indices, depth first."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield (*prefix, k)
            yield from paths_of(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield (*prefix, i)
            yield from paths_of(v, (*prefix, i))


def _copy(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _copy(v) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_copy(v) for v in doc]
    return doc


def _parent(doc: Any, path: Path_) -> Any:
    for k in path[:-1]:
        doc = doc[k]
    return doc


def mutate(doc: Any, path: Path_, how: str, value: Any = None) -> Any:
    """A copy of ``doc`` with the item at ``path`` set to ``value``, deleted, renamed to
    ``value`` (a string) or, in an array, duplicated."""
    out = _copy(doc)
    parent, last = _parent(out, path), path[-1]
    if how == "set":
        parent[last] = value
    elif how == "delete":
        del parent[last]
    elif how == "rename" and isinstance(parent, dict):
        parent[str(value)] = parent.pop(last)
    elif how == "duplicate" and isinstance(parent, list):
        parent.insert(int(last), _copy(parent[int(last)]))
    else:  # renaming an array entry or duplicating a key: the nearest meaning, a copy
        parent[last] = _copy(parent[last])
    return out


#: Text a TOML file can hold (every Unicode scalar value: no lone surrogates).
_text = st.text(st.characters(codec="utf-8"), max_size=12)
_keys = st.text(st.characters(codec="utf-8"), min_size=1, max_size=8)
_scalars = st.one_of(
    _text,
    st.sampled_from(["", "paper", "steps", "sine", "turbulence", "throttle", "elevator",
                     "servo", "ideal", "beard-mclain", "default", "ccntsm-hsmo", "normal"]),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.sampled_from([0, 1, -1, 7, 10**6]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, 5e-324]),
    st.booleans(),
    st.datetimes(timezones=st.just(dt.UTC)),
    st.datetimes(),
    st.dates(),
    st.times(),
)
#: Any TOML value: scalars, arrays, inline tables and arrays of tables, a few levels deep.
toml_values = st.recursive(
    _scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(_keys, inner, max_size=4),
        st.lists(st.dictionaries(_keys, inner, max_size=3),
                 min_size=1, max_size=3),
    ),
    max_leaves=8,
)


def _check_mission(doc: Any, path: Path) -> None:
    try:
        parse_mission(doc, path)
    except MissionError as e:
        assert str(e).startswith(str(path)), e
        assert "[" in str(e), f"no key named: {e}"


def _check_campaign(doc: Any, path: Path) -> None:
    try:
        parse_campaign(doc, path, "")
    except CampaignError as e:
        assert str(e).startswith(str(path)), e


@st.composite
def mutated(draw: st.DrawFn, files: list[Path]) -> tuple[Path, Any]:
    f = draw(st.sampled_from(files))
    doc = _DOCS[f]
    n = draw(st.integers(min_value=1, max_value=3))  # one to three mutations at once
    for _ in range(n):
        paths = list(paths_of(doc))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        how = draw(st.sampled_from(["set", "set", "set", "delete", "rename", "duplicate"]))
        value = (draw(_keys) if how == "rename"
                 else draw(toml_values) if how == "set" else None)
        doc = mutate(doc, path, how, value)
    return f, doc


def _fuzz(n: int) -> settings:
    return settings(max_examples=n, deadline=None, suppress_health_check=list(HealthCheck),
                    database=None)


@_fuzz(12000)
@given(mutated(MISSIONS))
def test_a_mutated_mission_is_a_mission_error_or_a_mission(case: tuple[Path, Any]) -> None:
    _check_mission(case[1], case[0])


@_fuzz(4000)
@given(mutated(CAMPAIGNS))
def test_a_mutated_campaign_is_a_campaign_error_or_a_campaign(case: tuple[Path, Any]) -> None:
    _check_campaign(case[1], case[0])


@_fuzz(3000)
@given(path=st.sampled_from(MISSIONS), where=st.floats(min_value=0.0, max_value=1.0),
       how=st.sampled_from(["truncate", "latin-1", "utf-16", "nul"]))
def test_a_damaged_mission_file_is_a_mission_error(path: Path, where: float, how: str,
                                                   tmp_path_factory: pytest.TempPathFactory
                                                   ) -> None:
    data = path.read_bytes()
    cut = int(where * len(data))
    if how == "truncate":
        data = data[:cut]
    elif how == "latin-1":
        data = data[:cut] + "é°±".encode("latin-1") + data[cut:]
    elif how == "utf-16":
        data = data[:cut] + "≠ é".encode("utf-16") + data[cut:]
    else:
        data = data[:cut] + b"\x00" + data[cut:]
    f = tmp_path_factory.mktemp("damaged") / path.name
    f.write_bytes(data)
    try:
        load_mission(f)
    except MissionError as e:
        assert str(e).startswith(str(f)), e


_TYPES: list[Any] = ["x", "", 3, -1, 0, 2.5, math.nan, math.inf, -math.inf, True, False,
                     dt.datetime(2026, 12, 24, 12, 0, tzinfo=dt.UTC),
                     dt.datetime(2026, 12, 24, 12, 0), dt.date(2026, 12, 24), dt.time(12, 0),
                     [], [1, "a"], [[1, 2]], {}, {"k": 1}, [{"k": 1}], [{}]]


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.name)
def test_every_toml_type_at_every_key_of_a_mission(path: Path) -> None:
    """Exhaustive: each of 22 values of every TOML type at each key path, and each key
    deleted (the case ``[[wind]] kind = []`` is among them)."""
    doc = _DOCS[path]
    for kp in paths_of(doc):
        for v in _TYPES:
            _check_mission(mutate(doc, kp, "set", v), path)
        _check_mission(mutate(doc, kp, "delete"), path)


def test_the_reported_case_is_a_mission_error() -> None:
    """``[[wind]] kind = []``: a list is no wind kind (it raised TypeError: unhashable)."""
    doc = _copy(_DOCS[REPO / "missions" / "paper.toml"])
    doc["wind"][0]["kind"] = []
    with pytest.raises(MissionError, match=r"\[wind\[0\]\.kind\] must be one of"):
        parse_mission(doc, REPO / "missions" / "paper.toml")
