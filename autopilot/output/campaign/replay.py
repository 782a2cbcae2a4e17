"""``flywing campaign CAMPAIGN.toml --out DIR --replay-worst``: fly a finished campaign's worst
runs again, in this process, into one Rerun recording (``--rerun-web``, ``--rrd``, …).

The worst runs are those ``DIR/summary.json`` lists (``worst`` of each controller).  Each is
re-flown from its sample's mission exactly as the campaign flew it (:func:`fly_run`, the
same function a Dask worker runs) and its row is compared with the one in ``DIR``'s
results: a replay that does not reproduce its row is reported (and the command exits 1),
so the recording shows the runs the report is about.  In the recording each run is its own
flight, named ``<controller> s<sample>`` (``/<controller>_s<sample>/`` in Rerun), so one
controller's several worst runs sit side by side.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.output.campaign.run import RunTask, campaign_digest, fly_run, read_rows
from autopilot.output.campaign.spec import Campaign, CampaignError


@dataclass(frozen=True, slots=True)
class Replay:
    """One worst run flown again: its name in the recording, its row now and as recorded."""

    name: str
    sample: int
    controller: str
    row: Mapping[str, Any]
    recorded: Mapping[str, Any]

    @property
    def differences(self) -> list[str]:
        """The row's keys whose values differ from the recorded ones (NaN equals NaN)."""
        out = []
        for k, v in self.recorded.items():
            w = self.row.get(k)
            if isinstance(v, float) and isinstance(w, float) and math.isnan(v) and math.isnan(w):
                continue
            if v != w:
                out.append(k)
        return out


class _Named:
    """A sink that files every flight under ``name`` instead of its controller's name."""

    def __init__(self, sink: Any, name: str) -> None:
        self._sink, self._name = sink, name

    def begin(self, controller: str, meta: Mapping[str, object]) -> None:
        self._sink.begin(self._name, {**meta, "controller": controller})

    def log_tick(self, row: Mapping[str, float]) -> None:
        self._sink.log_tick(row)

    def log_event(self, t_s: float, text: str, level: str = "info") -> None:
        self._sink.log_event(t_s, text, level)

    def end(self) -> None:
        self._sink.end()

    def close(self) -> None:  # the caller closes the real sink, once, after every replay
        pass


def worst_of(camp: Campaign, out: Path) -> list[tuple[int, str]]:
    """(sample, controller) of every worst run ``out``'s report lists, in its order.

    Raises :class:`CampaignError` when ``out`` holds no report, or one of another campaign.
    """
    manifest, summary = out / "campaign.json", out / "summary.json"
    if not manifest.is_file() or not summary.is_file():
        raise CampaignError(f"--replay-worst: {out} holds no finished campaign "
                            "(campaign.json and summary.json)")
    try:
        digest = json.loads(manifest.read_text(encoding="utf-8")).get("digest")
        worst = json.loads(summary.read_text(encoding="utf-8"))["worst"]
        pairs = [(int(w["sample"]), str(w["controller"])) for w in worst]
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise CampaignError(f"--replay-worst: {out}'s campaign.json or summary.json is "
                            f"unreadable ({exc})") from None
    if digest != campaign_digest(camp):
        raise CampaignError(f"--replay-worst: {out} holds another campaign (or another "
                            "seed, or its campaign or mission file changed)")
    return pairs


def replay_worst(camp: Campaign, out: Path, worst: Sequence[tuple[int, str]],
                 sinks: Sequence[Any] = ()) -> list[Replay]:
    """Fly the ``worst`` runs (:func:`worst_of` ``out``) again into ``sinks`` (not closed
    here); the replays."""
    rows = read_rows(out, camp)
    replays = []
    for sample, controller in worst:
        recorded = rows.get((sample, controller))
        if recorded is None:
            raise CampaignError(f"--replay-worst: the run of sample {sample} with {controller} "
                                f"is not in {out}'s results")
        s = camp.sample(sample)
        task = RunTask(sample, controller, s.seed, camp.mission_text(s), s.params)
        name = f"{controller} s{sample:05d}"
        row = fly_run(task, [_Named(k, name) for k in sinks])
        replays.append(Replay(name, sample, controller, row, recorded))
    return replays


__all__ = ["Replay", "replay_worst", "worst_of"]
