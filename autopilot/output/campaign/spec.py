"""Campaign files (``missions/campaigns/*.toml``): a base mission, the controllers, the number
of samples, a sampling design and the dispersions — validated before anything flies.

Sample ``i`` of a campaign is a mission: the base mission (with the campaign's
``[overrides]`` merged in) with every dispersed key set to its sampled value, its seed
set to the run seed, written as TOML text (:meth:`Campaign.mission_text`).  Its numbers
derive from the campaign seed and ``i`` alone (:meth:`Campaign.unit_sample`), so a
sample is the same whichever worker flies it, in whatever order, and ``flywing fly``
of that text re-flies it exactly.  See ``docs/campaigns.md`` for the format.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.mission.mission import AIRCRAFT_KEYS, Mission, MissionError, parse_mission
from autopilot.output.campaign import tomlw

SAMPLINGS = ("random", "sobol")
DISTS = ("uniform", "normal", "choice")
#: Metrics a campaign can rank its worst runs by (all: larger is worse).
RANK_METRICS = ("e_h_max_m", "e_h_rms_m", "e_v_max_mps", "e_v_rms_mps")
#: Set by the campaign itself: not to be dispersed.
RESERVED_KEYS = ("mission.seed", "mission.controllers", "mission.name")
MAX_RUNS = 10_000_000
_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_-]*)(?:\[(\d+)\])?$")


class CampaignError(ValueError):
    """A campaign file that cannot be run, with the file, key and reason."""


def _err(path: Path, key: str, msg: str) -> CampaignError:
    return CampaignError(f"{path}: [{key}] {msg}")


def _num(path: Path, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _err(path, key, f"must be a finite number, got {v!r}")
    return float(v)


def _check_keys(path: Path, where: str, tab: Mapping[str, Any], allowed: set[str]) -> None:
    unknown = sorted(set(tab) - allowed)
    if unknown:
        raise _err(path, where, f"unknown key(s) {unknown}; allowed: {sorted(allowed)}")


def _parts(key: str) -> list[tuple[str, int | None]]:
    out: list[tuple[str, int | None]] = []
    for part in key.split("."):
        m = _PART.match(part)
        if m is None:
            raise ValueError(f"{key!r} is not a mission key path (e.g. 'aircraft.mass_kg', "
                             "'fault[0].at_s')")
        out.append((m.group(1), int(m.group(2)) if m.group(2) is not None else None))
    return out


def get_path(doc: Mapping[str, Any], key: str) -> Any:
    """The value at ``key`` ('table.key', 'array[i].key') in a mission table, or None."""
    cur: Any = doc
    for name, idx in _parts(key):
        if not isinstance(cur, Mapping) or name not in cur:
            return None
        cur = cur[name]
        if idx is not None:
            if not isinstance(cur, list) or idx >= len(cur):
                return None
            cur = cur[idx]
    return cur


def set_path(doc: dict[str, Any], key: str, value: Any) -> None:
    """Set ``key`` in a mission table; missing tables are created, array elements are not."""
    parts = _parts(key)
    cur: Any = doc
    for n, (name, idx) in enumerate(parts):
        last = n == len(parts) - 1
        if idx is None:
            if last:
                cur[name] = value
                return
            nxt = cur.setdefault(name, {})
            if not isinstance(nxt, dict):
                raise ValueError(f"{key!r}: {name!r} is not a table")
            cur = nxt
            continue
        arr = cur.get(name)
        if not isinstance(arr, list) or idx >= len(arr):
            have = len(arr) if isinstance(arr, list) else 0
            raise ValueError(f"{key!r}: the mission has {have} {name!r} entries, no [{idx}]")
        if last:
            arr[idx] = value
            return
        if not isinstance(arr[idx], dict):
            raise ValueError(f"{key!r}: {name}[{idx}] is not a table")
        cur = arr[idx]


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> None:
    """Tables merged key by key; anything else (arrays of tables too) replaced."""
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(base.get(k), dict):
            _merge(base[k], v)
        else:
            base[k] = copy.deepcopy(v)


@dataclass(frozen=True, slots=True)
class Dispersion:
    """One dispersed mission key and its distribution.

    uniform: in [low, high]; normal: mean, std, truncated to [low, high] when given;
    choice: one of ``values``, equally likely.  relative: the sampled number is a
    factor on the nominal value (the base mission's, or the nominal aircraft's).
    """

    key: str
    name: str
    dist: str
    low: float = -math.inf
    high: float = math.inf
    mean: float = 0.0
    std: float = 0.0
    values: tuple[Any, ...] = ()
    relative: bool = False

    def draw(self, u: float) -> Any:
        """The sampled number (or choice) for a unit-interval coordinate ``u``."""
        if self.dist == "choice":
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.dist == "uniform":
            return self.low + u * (self.high - self.low)
        from scipy.stats import norm

        u = min(max(u, 1e-12), 1.0 - 1e-12)
        lo = float(norm.cdf((self.low - self.mean) / self.std))
        hi = float(norm.cdf((self.high - self.mean) / self.std))
        return float(min(max(self.mean + self.std * norm.ppf(lo + u * (hi - lo)),
                             self.low), self.high))

    def extremes(self) -> tuple[Any, ...]:
        """The values checked before a campaign runs (the ends of the range, every choice)."""
        if self.dist == "choice":
            return self.values
        if self.dist == "normal":
            lo = self.low if math.isfinite(self.low) else self.mean - 5.0 * self.std
            hi = self.high if math.isfinite(self.high) else self.mean + 5.0 * self.std
            return (lo, hi)
        return (self.low, self.high)


@dataclass(frozen=True, slots=True)
class Sample:
    """Sample ``index``: its run seed, dispersed values (by name) and mission table."""

    index: int
    seed: int
    params: Mapping[str, Any]
    mission: dict[str, Any]


@dataclass(frozen=True)
class Campaign:
    """A validated campaign (see the module docstring)."""

    path: Path
    name: str
    description: str
    mission_path: Path
    base: dict[str, Any]
    controllers: tuple[str, ...]
    runs: int
    sampling: str
    seed: int
    worst: int
    rank_by: str
    dispersions: tuple[Dispersion, ...]
    text: str

    def nominal(self, d: Dispersion) -> float:
        """The value a relative dispersion multiplies."""
        v = get_path(self.base, d.key)
        if v is None and d.key.startswith("aircraft."):
            from autopilot.model.params import params_for

            m = self.base.get("mission", {})
            p = params_for(m.get("drag", "printed"), m.get("prop_area", "printed"))
            v = getattr(p, d.key.split(".", 1)[1], None)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise _err(self.path, f"dispersion.{d.name}",
                       f"relative = true needs a numeric nominal value for {d.key!r}, and "
                       "the base mission has none: give the key in the mission or "
                       "[overrides], or disperse it absolutely")
        return float(v)

    def value(self, d: Dispersion, u: float) -> Any:
        """What key ``d.key`` is set to for unit coordinate ``u``."""
        x = d.draw(u)
        return x * self.nominal(d) if d.relative else x

    def unit_sample(self, index: int) -> np.ndarray:
        """Sample ``index``'s point of the unit cube (one coordinate per dispersion): from the
        campaign seed and ``index`` alone."""
        dim = len(self.dispersions)
        if dim == 0:
            return np.zeros(0)
        if self.sampling == "sobol":
            from scipy.stats import qmc

            eng = qmc.Sobol(dim, scramble=True, seed=np.random.default_rng([self.seed, 0]))
            if index:
                eng.fast_forward(index)
            return np.asarray(eng.random(1)[0], dtype=float)
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, index, 1]))
        return rng.random(dim)

    def run_seed(self, index: int) -> int:
        """The mission seed of sample ``index`` (its sensor noise and turbulence)."""
        return int(np.random.SeedSequence([self.seed, index]).generate_state(1)[0]) & 0x7FFFFFFF

    def sample(self, index: int) -> Sample:
        """Sample ``index`` (see the module docstring)."""
        u = self.unit_sample(index)
        doc = copy.deepcopy(self.base)
        params: dict[str, Any] = {}
        for d, ui in zip(self.dispersions, u, strict=True):
            v = self.value(d, float(ui))
            params[d.name] = v
            set_path(doc, d.key, v)
        seed = self.run_seed(index)
        m = doc.setdefault("mission", {})
        m["name"] = f"{self.name}-s{index:05d}"
        m["seed"] = seed
        m["controllers"] = list(self.controllers)
        return Sample(index, seed, params, doc)

    def mission_text(self, sample: Sample) -> str:
        """Sample's mission as a TOML file that ``flywing fly`` re-flies exactly."""
        header = (f"Sample {sample.index} of campaign {self.name!r} ({self.path.name}, "
                  f"seed {self.seed}): base mission {self.mission_path.name}, dispersed:\n"
                  + "".join(f"  {k} = {v!r}\n" for k, v in sample.params.items())
                  + "Generated by flywing campaign; fly it with:\n"
                  + f"  flywing fly THIS_FILE --controller {self.controllers[0]}")
        return tomlw.dumps(sample.mission, header)

    def mission_of(self, sample: Sample, where: Path | None = None) -> Mission:
        """The validated mission of a sample (through its TOML text, as ``fly`` reads it)."""
        text = self.mission_text(sample)
        p = where or Path(f"{self.name}-s{sample.index:05d}.toml")
        return parse_mission(tomllib.loads(text), p)

    def check_samples(self, runs: int) -> None:
        """Every sample's mission parses: a bad combination is refused before anything runs."""
        for i in range(runs):
            s = self.sample(i)
            try:
                self.mission_of(s)
            except MissionError as exc:
                raise CampaignError(f"{self.path}: sample {i} ({dict(s.params)}) is not a "
                                    f"valid mission: {exc}") from exc


def _dispersion(path: Path, i: int, d: Any, names: set[str]) -> Dispersion:
    where = f"dispersion[{i}]"
    if not isinstance(d, dict):
        raise _err(path, where, "must be a table")
    _check_keys(path, where, d, {"key", "name", "dist", "low", "high", "mean", "std", "values",
                                 "relative"})
    key = d.get("key")
    if not isinstance(key, str) or not key:
        raise _err(path, f"{where}.key", "is required: the mission key path to disperse, "
                                         "e.g. 'aircraft.mass_kg' or 'fault[0].at_s'")
    try:
        _parts(key)
    except ValueError as exc:
        raise _err(path, f"{where}.key", str(exc)) from exc
    if key in RESERVED_KEYS:
        raise _err(path, f"{where}.key", f"{key!r} is set by the campaign itself")
    default = key.removeprefix("aircraft.") if key.startswith("aircraft.") else key
    name = d.get("name", re.sub(r"[^A-Za-z0-9]+", "_", default).strip("_"))
    if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_]+$", name):
        raise _err(path, f"{where}.name", f"must be letters, digits and _, got {name!r}")
    if name in names:
        raise _err(path, f"{where}.name", f"{name!r} is dispersed twice")
    names.add(name)
    dist = d.get("dist", "uniform")
    if dist not in DISTS:
        raise _err(path, f"{where}.dist", f"must be one of {DISTS}, got {dist!r}")
    relative = d.get("relative", False)
    if not isinstance(relative, bool):
        raise _err(path, f"{where}.relative", f"must be true or false, got {relative!r}")
    allowed = {"choice": {"values"}, "uniform": {"low", "high"},
               "normal": {"mean", "std", "low", "high"}}[dist]
    extra = sorted(set(d) & {"low", "high", "mean", "std", "values"} - allowed)
    if extra:
        raise _err(path, where, f"{extra} do not apply to dist = {dist!r} (it takes "
                                f"{sorted(allowed)})")
    if dist == "choice":
        vals = d.get("values")
        if not isinstance(vals, list) or not vals:
            raise _err(path, f"{where}.values", "must be a non-empty list")
        kinds = {type(v) for v in vals}
        if kinds - {int, float, str, bool} or (str in kinds and len(kinds) > 1):
            raise _err(path, f"{where}.values", "must be all numbers or all strings")
        if relative and str in kinds:
            raise _err(path, f"{where}.relative", "a choice of strings cannot be relative")
        return Dispersion(key, name, dist, values=tuple(vals), relative=relative)
    for k in allowed - {"low", "high"}:
        if k not in d:
            raise _err(path, f"{where}.{k}", f"is required for dist = {dist!r}")
    if dist == "uniform":
        for k in ("low", "high"):
            if k not in d:
                raise _err(path, f"{where}.{k}", "is required for dist = 'uniform'")
    low = _num(path, f"{where}.low", d["low"]) if "low" in d else -math.inf
    high = _num(path, f"{where}.high", d["high"]) if "high" in d else math.inf
    if not low < high:
        raise _err(path, where, f"needs low < high, got low = {low:g}, high = {high:g}")
    mean = _num(path, f"{where}.mean", d.get("mean", 0.0))
    std = _num(path, f"{where}.std", d.get("std", 0.0))
    if dist == "normal":
        if std <= 0.0:
            raise _err(path, f"{where}.std", f"must be > 0, got {std:g}")
        if not low <= mean <= high:
            raise _err(path, f"{where}.mean", f"{mean:g} is outside [low, high] = "
                                              f"[{low:g}, {high:g}]")
    return Dispersion(key, name, dist, low, high, mean, std, relative=relative)


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign file (and its base mission); raise :class:`CampaignError`
    on any problem, before anything is flown."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
    except FileNotFoundError as exc:
        raise CampaignError(f"{p}: no such campaign file") from exc
    except IsADirectoryError as exc:
        raise CampaignError(f"{p}: is a directory; a campaign is a TOML file") from exc
    except UnicodeDecodeError as exc:
        raise CampaignError(f"{p}: not UTF-8 text (byte {exc.start})") from exc
    except OSError as exc:
        raise CampaignError(f"{p}: cannot be read: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{p}: not valid TOML: {exc}") from exc
    except RecursionError as exc:  # absurdly nested arrays or tables
        raise CampaignError(f"{p}: nested too deeply to be a campaign") from exc
    return parse_campaign(raw, p, text)


def parse_campaign(raw: Mapping[str, Any], p: Path, text: str) -> Campaign:
    """Validate a campaign document already read from ``p`` as ``text`` (its base mission is
    found relative to ``p``); raise :class:`CampaignError` on any problem."""
    from autopilot import controllers as registry
    from autopilot.mission.mission import load_mission

    _check_keys(p, "top level", raw, {"campaign", "overrides", "dispersion"})
    c = raw.get("campaign")
    if not isinstance(c, dict):
        raise _err(p, "campaign", "a [campaign] table is required")
    _check_keys(p, "campaign", c, {"name", "description", "mission", "controllers", "runs",
                                   "sampling", "seed", "worst", "rank_by"})
    name = c.get("name", p.stem)
    if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_.-]+$", name):
        raise _err(p, "campaign.name", f"must be letters, digits, '_', '-', '.', got {name!r}")
    mission_rel = c.get("mission")
    if not isinstance(mission_rel, str) or not mission_rel:
        raise _err(p, "campaign.mission", "is required: the base mission file, relative to "
                                          "this file (e.g. '../paper.toml')")
    mission_path = (p.parent / mission_rel).resolve()
    try:
        load_mission(mission_path)  # the base alone is a valid mission
        base = tomllib.loads(mission_path.read_text(encoding="utf-8"))
    except MissionError as exc:
        raise _err(p, "campaign.mission", str(exc)) from exc
    over = raw.get("overrides", {})
    if not isinstance(over, dict):
        raise _err(p, "overrides", "must be a table: a partial mission merged into the base")
    _merge(base, over)
    known = registry.names()
    base_ms = base.get("mission")
    ctrls = c.get("controllers", base_ms.get("controllers", ["ccntsm-hsmo"])
                  if isinstance(base_ms, dict) else ["ccntsm-hsmo"])
    if ctrls == "all":
        ctrls = list(known)
    if isinstance(ctrls, str):
        ctrls = [ctrls]
    if (not isinstance(ctrls, list) or not ctrls
            or any(not isinstance(x, str) or x not in known for x in ctrls)
            or len(set(ctrls)) != len(ctrls)):
        raise _err(p, "campaign.controllers", f"must be 'all' or a list of distinct names "
                                              f"from {list(known)}, got {ctrls!r}")
    runs = c.get("runs", 100)
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= MAX_RUNS:
        raise _err(p, "campaign.runs", f"must be an integer in [1, {MAX_RUNS}], got {runs!r}")
    sampling = c.get("sampling", "random")
    if sampling not in SAMPLINGS:
        raise _err(p, "campaign.sampling", f"must be one of {SAMPLINGS}, got {sampling!r}")
    seed = c.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _err(p, "campaign.seed", f"must be an integer ≥ 0, got {seed!r}")
    worst = c.get("worst", 3)
    if isinstance(worst, bool) or not isinstance(worst, int) or not 0 <= worst <= 100:
        raise _err(p, "campaign.worst", f"must be an integer in [0, 100], got {worst!r}")
    rank_by = c.get("rank_by", "e_h_max_m")
    if rank_by not in RANK_METRICS:
        raise _err(p, "campaign.rank_by", f"must be one of {RANK_METRICS}, got {rank_by!r}")
    items = raw.get("dispersion", [])
    if not isinstance(items, list):
        raise _err(p, "dispersion", "must be an array of tables [[dispersion]]")
    names: set[str] = set()
    disp = tuple(_dispersion(p, i, d, names) for i, d in enumerate(items))
    keys = [d.key for d in disp]
    if len(set(keys)) != len(keys):
        raise _err(p, "dispersion", f"a key is dispersed twice: {keys}")
    camp = Campaign(p, name, str(c.get("description", "")), mission_path, base, tuple(ctrls),
                    runs, sampling, seed, worst, rank_by, disp, text)
    _check_extremes(camp)
    return camp


def _check_extremes(camp: Campaign) -> None:
    """The merged base, and each dispersion at each end of its range with the others at the
    base, are valid missions (the mission parser names what is wrong)."""
    def check(doc: dict[str, Any], what: str) -> None:
        try:
            parse_mission(tomllib.loads(tomlw.dumps(doc)), camp.path)
        except MissionError as exc:
            msg = str(exc).removeprefix(f"{camp.path}: ")
            raise CampaignError(f"{camp.path}: {what}: {msg}") from exc

    check(copy.deepcopy(camp.base), "the base mission with [overrides]")
    for i, d in enumerate(camp.dispersions):
        if d.key.startswith("aircraft.") and d.key.split(".", 1)[1] not in AIRCRAFT_KEYS:
            raise _err(camp.path, f"dispersion[{i}].key",
                       f"{d.key!r}: the [aircraft] keys are {sorted(AIRCRAFT_KEYS)}")
        if d.relative:
            camp.nominal(d)
        for x in d.extremes():
            doc = copy.deepcopy(camp.base)
            v = x * camp.nominal(d) if d.relative else x
            try:
                set_path(doc, d.key, v)
            except ValueError as exc:
                raise _err(camp.path, f"dispersion[{i}].key", str(exc)) from exc
            check(doc, f"[dispersion[{i}]] {d.key} = {v!r}")


__all__ = ["Campaign", "CampaignError", "Dispersion", "Sample", "get_path", "load_campaign",
           "set_path"]
