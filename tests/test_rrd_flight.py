"""A real flight recorded with ``flywing fly --rrd`` reads back with the Rerun SDK (no viewer)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from autopilot.app.cli import main
from autopilot.output.sinks.rerun_sink import path_segment, series_path

SHORT = """
[mission]
name = "short"
duration_s = 2.0
controllers = ["ccntsm-hsmo"]
[reference]
kind = "paper"
[[wind]]
kind = "sine"
amplitude_mps = 3.0
"""


def test_fly_with_rrd_reads_back(tmp_path: Path) -> None:
    from test_rerun_sink import read_rrd

    mission = tmp_path / "short.toml"
    mission.write_text(SHORT, encoding="utf-8")
    rrd, out = tmp_path / "flight.rrd", tmp_path / "out"
    assert main(["fly", str(mission), "--out", str(out), "--rrd", str(rrd), "--no-plots",
                 "--rerun-rate", "50"]) == 0
    temporal, _static = read_rrd(rrd)
    seg = path_segment("ccntsm-hsmo")
    h_path = series_path(seg, "h_m")
    assert h_path in temporal, sorted(temporal)[:20]
    for key in ("h_ref_m", "e_h_m", "e_v_mps", "elevator_cmd_rad", "throttle_pos", "s_h"):
        assert series_path(seg, key) in temporal, key
    t_ns = temporal[h_path]["t_ns"]
    assert len(t_ns) == 101  # 2 s at 50 Hz, both ends
    values = next(v for k, v in temporal[h_path].items() if k != "t_ns")
    with (out / "ccntsm-hsmo" / "timeseries.csv").open() as fh:
        rows = {round(float(r["t_s"]) * 1000): float(r["h_m"]) for r in csv.DictReader(fh)}
    for t, v in zip(t_ns[::10], values[::10], strict=True):
        logged = v[0] if isinstance(v, list) else v
        assert logged == pytest.approx(rows[round(t / 1e6)], abs=1e-6)
