"""The Rerun sink, on synthetic ticks: what goes into an .rrd file, read back with the Rerun SDK.

No viewer is started: recordings are saved to ``tmp_path`` and read with
``rerun.chunk.RrdReader`` (rerun-sdk 0.41 has no ``rerun.dataframe``).
Expected values come from the synthetic inputs and from independent geometry
(scipy's rotations), never from the sink's own helpers.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import unicodedata
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from autopilot import controllers
from autopilot.core.signals import flight_schema
from autopilot.output.sinks import ROW_KEYS, RerunSink, Sink
from autopilot.output.sinks import rerun_sink as rs

REPO = Path(__file__).resolve().parents[1]
CONTROLLERS = ("ccntsm-hsmo", "cndi-eso")
#: Every column a flight of the paper's scheme logs.
COLUMNS = flight_schema(controllers.get("ccntsm-hsmo").signals).names


def synthetic_row(t_s: float, k: int) -> dict[str, float]:
    """A tick of controller number ``k``: smooth, distinct functions of time for every key."""
    row = {key: math.sin(0.37 * i + t_s) + 0.1 * k for i, key in enumerate(ROW_KEYS)}
    row.update(
        t_s=t_s,
        h_m=15.0 + 0.5 * t_s + 0.01 * k + 0.001 * math.sin(7.0 * t_s),
        h_ref_m=15.0 + 0.5 * t_s,
        x_n_m=25.0 * t_s,
        y_e_m=3.0 * math.sin(t_s) + k,
        phi_rad=0.2 * math.sin(t_s),
        theta_rad=0.1 + 0.05 * math.cos(t_s),
        psi_rad=0.3 * t_s,
        wind_n_mps=3.0 * math.sin(t_s),
        wind_e_mps=-1.0,
        wind_d_mps=0.5,
        saturated=0.0,
        guard=1.0 if 1.0 <= t_s < 1.5 else 0.0,
    )
    return row


def fly(sink: Sink, controllers: tuple[str, ...], n_ticks: int, dt_s: float,
        row: Callable[[float, int], dict[str, float]] = synthetic_row) -> None:
    """What the runner does: begin, ticks, events, end per controller; close once."""
    for k, name in enumerate(controllers):
        sink.begin(name, {"mission": "synthetic", "k": k})
        sink.log_event(0.0, f"{name} takes off", "info")
        for i in range(n_ticks):
            sink.log_tick(row(i * dt_s, k))
        sink.log_event((n_ticks - 1) * dt_s, "landed", "warning")
        sink.end()
    sink.close()


def read_rrd(path: Path) -> tuple[dict[str, dict[str, list[Any]]], dict[str, dict[str, Any]]]:
    """Temporal data per entity ({"t_ns": […], component: […]}, time-sorted) and static data."""
    temporal: dict[str, dict[str, list[Any]]] = defaultdict(lambda: defaultdict(list))
    static: dict[str, dict[str, Any]] = defaultdict(dict)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n != "rerun.controls.RowId"]
        if chunk.is_static:
            for name in names:
                static[chunk.entity_path][name] = batch.column(name).to_pylist()[-1]
            continue
        assert "sim_time" in chunk.timeline_names, chunk.entity_path
        assert set(chunk.timeline_names) == {"sim_time"}, chunk.timeline_names
        entity = temporal[chunk.entity_path]
        entity["t_ns"] += batch.column("sim_time").cast("int64").to_pylist()
        for name in names:
            if name != "sim_time":
                entity[name] += batch.column(name).to_pylist()
    for entity in temporal.values():
        order = np.argsort(entity["t_ns"], kind="stable")
        for name in list(entity):
            entity[name] = [entity[name][i] for i in order]
    return temporal, static


@pytest.fixture(scope="module")
def two_controllers(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RerunSink]:
    """3 s of 1 kHz ticks for two controllers, decimated to 50 Hz, in chunks of 37 rows."""
    path = tmp_path_factory.mktemp("rrd") / "flight.rrd"
    sink = RerunSink("save", path, decimate_hz=50.0, chunk_rows=37)
    fly(sink, CONTROLLERS, n_ticks=3001, dt_s=1e-3)
    return path, sink


def test_importing_sinks_does_not_import_rerun() -> None:
    code = "import sys, autopilot.output.sinks; print('rerun' in sys.modules)"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, check=True,
                         capture_output=True, text=True)
    assert out.stdout.strip() == "False"


def test_rerun_sink_is_a_sink() -> None:
    assert isinstance(RerunSink.__new__(RerunSink), Sink)


SHARED_KEYS = ("h_ref_m", "v_ref_mps", "elevator_eff", "throttle_eff", "wind_along_mps",
               "wind_n_mps", "wind_e_mps", "wind_d_mps", "d_h_true", "d_v_true")


def test_entity_paths_and_sample_counts(two_controllers: tuple[Path, RerunSink]) -> None:
    path, sink = two_controllers
    temporal, static = read_rrd(path)
    # Ticks at i ms, i = 0..3000, kept every 20 ms: t = 0, 0.02, …, 3.00 → 151 samples.
    expected = 3000 // 20 + 1
    times = [round(i * 0.02 * 1e9) for i in range(expected)]
    first, second = CONTROLLERS
    for name in CONTROLLERS:
        assert sink.logged_rows(name) == expected
        for key in ROW_KEYS:
            if key == "t_s" or key in SHARED_KEYS:
                continue
            series = temporal[f"/{name}/{rs._BY_KEY[key].group}/{key}"]
            assert series["t_ns"] == times, key
            assert static[f"/{name}/{rs._BY_KEY[key].group}/{key}"]["SeriesLines:names"] == [
                f"{rs._BY_KEY[key].label} · {name}"]
    # Commands and truths of the mission are logged once, under /truth/, by the first
    # controller; the second one logs its own copy only of those whose values differ.
    for key in SHARED_KEYS:
        group = rs._BY_KEY[key].group
        shared = f"/truth/{group}/{key}"
        assert temporal[shared]["t_ns"] == times, key
        assert static[shared]["SeriesLines:names"] == [rs._BY_KEY[key].label]
        assert f"/{first}/{group}/{key}" not in temporal, key
        differs = any(synthetic_row(t * 1e-9, 1)[key] != synthetic_row(t * 1e-9, 0)[key]
                      for t in times)
        own = f"/{second}/{group}/{key}"
        if differs:
            assert temporal[own]["t_ns"] == times, key
            assert static[own]["SeriesLines:names"] == [f"{rs._BY_KEY[key].label} · {second}"]
            assert [v[0] for v in temporal[own]["Scalars:scalars"]] == pytest.approx(
                [synthetic_row(t * 1e-9, 1)[key] for t in times], abs=1e-12)
        else:
            assert own not in temporal, key
    assert {s.key for s in rs.SERIES if s.shared} == set(SHARED_KEYS)
    assert rs.series_path(second, "h_ref_m") == "/truth/altitude/h_ref_m"
    assert rs.series_path(second, "h_ref_m", shared=False) == f"/{second}/altitude/h_ref_m"
    assert f"/{second}/altitude/h_ref_m" not in temporal  # identical command: drawn once
    assert f"/{second}/environment/throttle_eff" in temporal  # differs (synthetic): its own
    for name in CONTROLLERS:
        for entity in ("aircraft", "trail", "h_ref", "h_error", "wind"):
            assert len(temporal[f"/{name}/world/{entity}"]["t_ns"]) == expected, entity
        assert "Mesh3D:vertex_positions" in static[f"/{name}/world/aircraft"]
        assert "TextDocument:text" in static[f"/{name}/meta"]
    assert "ViewCoordinates:xyz" in static["/"]


def test_logged_altitude_equals_input(two_controllers: tuple[Path, RerunSink]) -> None:
    path, _ = two_controllers
    temporal, _ = read_rrd(path)
    for k, name in enumerate(CONTROLLERS):
        series = temporal[f"/{name}/altitude/h_m"]
        for t_ns, value in zip(series["t_ns"], series["Scalars:scalars"], strict=True):
            # The logged tick is the one at t = t_ns exactly (i ms with i a multiple of 20).
            i = round(t_ns / 1e6)
            assert t_ns == round(i * 1e-3 * 1e9)
            assert value == [synthetic_row(i * 1e-3, k)["h_m"]]


def test_world_geometry(two_controllers: tuple[Path, RerunSink]) -> None:
    path, _ = two_controllers
    temporal, _ = read_rrd(path)
    k, name = 1, CONTROLLERS[1]
    aircraft = temporal[f"/{name}/world/aircraft"]
    ghost = temporal[f"/{name}/world/h_ref"]
    wind = temporal[f"/{name}/world/wind"]
    trail = temporal[f"/{name}/world/trail"]
    previous = None
    for j, t_ns in enumerate(aircraft["t_ns"]):
        row = synthetic_row(round(t_ns / 1e6) * 1e-3, k)
        enu = np.array([row["y_e_m"], row["x_n_m"], row["h_m"]])
        np.testing.assert_allclose(aircraft["Transform3D:translation"][j][0], enu, rtol=1e-6)
        # Body axes FRD → ENU: the nose points along the heading ψ (from north towards east),
        # raised by θ; the right wing dips by φ.
        rot = Rotation.from_quat(aircraft["Transform3D:quaternion"][j][0])  # (x, y, z, w)
        phi, theta, psi = row["phi_rad"], row["theta_rad"], row["psi_rad"]
        nose = [math.sin(psi) * math.cos(theta), math.cos(psi) * math.cos(theta), math.sin(theta)]
        np.testing.assert_allclose(rot.apply([1.0, 0.0, 0.0]), nose, atol=1e-6)
        assert rot.apply([0.0, 1.0, 0.0])[2] == pytest.approx(
            -math.sin(phi) * math.cos(theta), abs=1e-6)
        np.testing.assert_allclose(ghost["Ellipsoids3D:centers"][j][0],
                                   [row["y_e_m"], row["x_n_m"], row["h_ref_m"]], rtol=1e-6)
        np.testing.assert_allclose(wind["Arrows3D:origins"][j][0], enu, rtol=1e-6)
        np.testing.assert_allclose(wind["Arrows3D:vectors"][j][0],
                                   [row["wind_e_mps"], row["wind_n_mps"], -row["wind_d_mps"]],
                                   atol=1e-6)
        # The trail is one segment per logged tick, from the previous position to this one,
        # continuous across the 37-row chunks.
        start, end = trail["LineStrips3D:strips"][j][0]
        np.testing.assert_allclose(end, enu, rtol=1e-6)
        np.testing.assert_allclose(start, enu if previous is None else previous, rtol=1e-6)
        previous = enu


def test_events_text_log(two_controllers: tuple[Path, RerunSink]) -> None:
    path, _ = two_controllers
    temporal, _ = read_rrd(path)
    events = temporal[f"/{CONTROLLERS[0]}/events"]
    logged = list(zip(events["t_ns"], events["TextLog:text"], events["TextLog:level"],
                      strict=True))
    assert logged == [
        (0, [f"{CONTROLLERS[0]} takes off"], ["INFO"]),
        (1_000_000_000, ["guard 0 → 1"], ["WARN"]),  # guard flag set at t = 1.0 s …
        (1_500_000_000, ["guard 1 → 0"], ["INFO"]),  # … and cleared at 1.5 s, between samples
        (3_000_000_000, ["landed"], ["WARN"]),
    ]


def read_blueprint(path: Path) -> dict[str, dict[str, Any]]:
    """The saved default blueprint: per blueprint entity, its components (pyarrow arrays)."""
    reader = RrdReader(path)
    blueprints = reader.blueprints()
    assert len(blueprints) == 1, "a saved recording carries exactly one default blueprint"
    parts: dict[str, dict[str, Any]] = defaultdict(dict)
    for chunk in reader.stream(store=blueprints[0]):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:  # Archetype:component (not row ids or blueprint time)
                parts[chunk.entity_path][name] = batch.column(name)
    return parts


def test_blueprint_overlays_every_controller(two_controllers: tuple[Path, RerunSink]) -> None:
    path, _ = two_controllers
    parts = read_blueprint(path)
    queries = [q for p in parts.values() if "ViewContents:query" in p
               for q in p["ViewContents:query"].to_pylist()]
    names = [n[0] for p in parts.values() if "ViewBlueprint:display_name" in p
             for n in p["ViewBlueprint:display_name"].to_pylist()]
    assert ["/ccntsm-hsmo/tracking/e_h_m", "/cndi-eso/tracking/e_h_m"] in queries
    assert ["/ccntsm-hsmo/observer_h/e_h_dot_hat", "/cndi-eso/observer_h/e_h_dot_hat",
            "/ccntsm-hsmo/observer_h/e_h_dot_true", "/cndi-eso/observer_h/e_h_dot_true"] in queries
    # A shared command once, and any controller's own copy (drawn only where it differs).
    assert ["/ccntsm-hsmo/altitude/h_m", "/cndi-eso/altitude/h_m", "/truth/altitude/h_ref_m",
            "/ccntsm-hsmo/altitude/h_ref_m", "/cndi-eso/altitude/h_ref_m"] in queries
    assert ["/ccntsm-hsmo/world/**", "/cndi-eso/world/**"] in queries
    assert "(a) altitude error e_h (m)" in names
    # Every scalar series in the file is in some plot.
    _, static = read_rrd(path)
    plotted = {q for query in queries for q in query}
    series = {e for e in static if "SeriesLines:names" in static[e]}
    assert series and series <= plotted, sorted(series - plotted)


def test_blueprint_opens_clean(two_controllers: tuple[Path, RerunSink]) -> None:
    path, _ = two_controllers
    parts = read_blueprint(path)
    views = {p: c["ViewBlueprint:class_identifier"].to_pylist()[-1][0]
             for p, c in parts.items() if "ViewBlueprint:class_identifier" in c}
    plots = [p for p, kind in views.items() if kind == "TimeSeries"]
    assert len(plots) == sum(len(tab) for _, tab in rs.PLOT_TABS) + 1  # + "other keys"
    infinite = 3  # TimeRangeBoundary union: 1 cursor-relative, 2 absolute, 3 infinite
    for view in plots:
        # The x axis spans the whole recording, whatever the cursor.
        ranges = parts[f"{view}/TimeAxis"]["TimeAxis:view_range"].flatten()
        for boundary in ("start", "end"):
            assert ranges.field(boundary).type_codes.to_pylist() == [infinite], view
        assert parts[f"{view}/PlotLegend"]["PlotLegend:corner"].to_pylist()[-1][0] in (1, 2, 3, 4)
    corners = {c: i for i, c in enumerate(("LeftTop", "RightTop", "LeftBottom", "RightBottom"), 1)}
    legend_of = {parts[v]["ViewBlueprint:display_name"].to_pylist()[-1][0]:
                 parts[f"{v}/PlotLegend"]["PlotLegend:corner"].to_pylist()[-1][0] for v in plots}
    for _, tab in rs.PLOT_TABS:
        for plot in tab:
            assert legend_of[plot.title] == corners[plot.legend], plot.title
    collapsed, paused = 2, 1
    for panel in ("/blueprint_panel", "/selection_panel"):
        assert parts[panel]["PanelBlueprint:state"].to_pylist() == [[collapsed]], panel
    assert parts["/time_panel"]["TimePanelBlueprint:play_state"].to_pylist() == [[paused]]
    assert parts["/time_panel"]["TimePanelBlueprint:timeline"].to_pylist() == [["sim_time"]]


def test_eye_sees_the_aircraft(two_controllers: tuple[Path, RerunSink]) -> None:
    path, _ = two_controllers
    parts = read_blueprint(path)
    (eye,) = [c for p, c in parts.items() if p.endswith("/EyeControls3D")]
    assert eye["EyeControls3D:tracking_entity"].to_pylist() == [["/ccntsm-hsmo/world/aircraft"]]
    position = np.array(eye["EyeControls3D:position"].to_pylist()[0][0])
    target = np.array(eye["EyeControls3D:look_target"].to_pylist()[0][0])
    # Tracking keeps this distance: the wing must fill between a tenth of the viewer's
    # default 55° vertical field of view and all of it.
    distance = float(np.linalg.norm(position - target))
    wing_angle = 2.0 * math.degrees(math.atan(0.5 * rs.WING_SPAN_M / distance))
    assert 5.5 <= wing_angle <= 55.0, (distance, wing_angle)
    assert position[2] > target[2]  # from above


def test_labels_have_no_combining_marks() -> None:
    # The viewer's font drops combining marks ("δ̇T" shows as "δT").
    texts = [s.label for s in rs.SERIES] + [name for name, _ in rs.PLOT_TABS]
    texts += [plot.title for _, tab in rs.PLOT_TABS for plot in tab]
    for text in texts:
        assert not [c for c in text if unicodedata.combining(c)], text
        assert unicodedata.normalize("NFC", text) == text, text


def test_every_row_key_is_plotted_once() -> None:
    plotted = [key for _, plots in rs.PLOT_TABS for plot in plots for key in plot.keys]
    assert len(plotted) == len(set(plotted))
    assert sorted(s.key for s in rs.SERIES) == sorted(plotted)
    # Every key the runner writes and every key of the Sink protocol has its place.
    assert (set(ROW_KEYS) | set(COLUMNS)) - {"t_s"} <= set(plotted)


def test_heading_is_wrapped(tmp_path: Path) -> None:
    cases = [math.pi, -math.pi, 3.0 * math.pi, 2.0 * math.pi - 1e-9, 0.0, -0.5, 7.0]
    # (−π, π]: π stays, −π becomes π; otherwise the angle minus the nearest multiple of 2π.
    expected = [math.pi, math.pi, math.pi, -1e-9, 0.0, -0.5, 7.0 - 2.0 * math.pi]
    np.testing.assert_allclose(rs.wrap_angle(cases), expected, rtol=0, atol=1e-12)

    path = tmp_path / "psi.rrd"

    def turning(t_s: float, k: int) -> dict[str, float]:
        return {"t_s": t_s, "h_m": 10.0, "psi_rad": 2.0 * t_s}  # two and a half turns

    fly(RerunSink("save", path, decimate_hz=None), ("a",), 81, 0.1, turning)
    temporal, _ = read_rrd(path)
    logged = [v[0] for v in temporal["/a/attitude/psi_rad"]["Scalars:scalars"]]
    psi = [2.0 * i * 0.1 for i in range(81)]
    assert logged == pytest.approx([math.atan2(math.sin(p), math.cos(p)) for p in psi], abs=1e-9)
    assert all(-math.pi < v <= math.pi for v in logged)
    # The attitude itself is not wrapped: the nose follows ψ all the way round.
    quats = temporal["/a/world/aircraft"]["Transform3D:quaternion"]
    for p, q in zip(psi, quats, strict=True):
        nose = Rotation.from_quat(q[0]).apply([1.0, 0.0, 0.0])
        np.testing.assert_allclose(nose, [math.sin(p), math.cos(p), 0.0], atol=1e-6)  # float32


def test_shared_series_extend_and_split(tmp_path: Path) -> None:
    path = tmp_path / "shared.rrd"

    def row(t_s: float, k: int) -> dict[str, float]:
        # The command is the same for both until t = 1.5 s, then b's differs.
        h_ref = 10.0 + (1.0 if k == 1 and t_s >= 1.45 else 0.0)
        return {"t_s": t_s, "h_m": 9.0 + k, "h_ref_m": h_ref, "wind_n_mps": math.sin(t_s)}

    sink = RerunSink("save", path, decimate_hz=None, chunk_rows=10)
    for k, (name, n) in enumerate((("a", 20), ("b", 30))):  # b flies longer
        sink.begin(name, {})
        for i in range(n):
            sink.log_tick(row(i * 0.1, k))
        sink.end()
    sink.close()
    temporal, static = read_rrd(path)
    ns = [round(i * 0.1 * 1e9) for i in range(30)]
    # The wind is the same: a logs it for 0..1.9 s, b adds 2.0..2.9 s, nothing of its own.
    assert temporal["/truth/environment/wind_n_mps"]["t_ns"] == ns
    assert [v[0] for v in temporal["/truth/environment/wind_n_mps"]["Scalars:scalars"]] == \
        pytest.approx([math.sin(t * 1e-9) for t in ns], abs=1e-12)
    assert "/b/environment/wind_n_mps" not in temporal
    # b's command matches in its first chunk (0..0.9 s) and differs in the second (1.0..1.9 s):
    # from that chunk on it has its own copy, and /truth keeps a's.
    assert temporal["/truth/altitude/h_ref_m"]["t_ns"] == ns[:20]
    assert [v[0] for v in temporal["/truth/altitude/h_ref_m"]["Scalars:scalars"]] == [10.0] * 20
    own = temporal["/b/altitude/h_ref_m"]
    assert own["t_ns"] == ns[10:]
    assert [v[0] for v in own["Scalars:scalars"]] == [row(t * 1e-9, 1)["h_ref_m"] for t in ns[10:]]
    assert static["/b/altitude/h_ref_m"]["SeriesLines:names"] == ["H_d · b"]
    assert static["/truth/altitude/h_ref_m"]["SeriesLines:names"] == ["H_d"]


def test_decimation_at_a_rate_that_does_not_divide(tmp_path: Path) -> None:
    # 120 Hz ticks for 3 s: every 20 ms bin holds two or three ticks; the first of each is kept,
    # so the count is the number of bins touched, floor(t_last · 50) + 1.
    path = tmp_path / "d.rrd"
    n = 360
    fly(RerunSink("save", path, decimate_hz=50.0), ("a",), n_ticks=n, dt_s=1 / 120)
    temporal, _ = read_rrd(path)
    t_ns = temporal["/a/altitude/h_m"]["t_ns"]
    assert len(t_ns) == math.floor((n - 1) / 120 * 50) + 1 == 150
    # Kept ticks are those whose index i satisfies floor(50 i / 120) > floor(50 (i−1) / 120).
    kept = [i for i in range(n) if i == 0 or (50 * i) // 120 > (50 * (i - 1)) // 120]
    assert t_ns == [round(i / 120 * 1e9) for i in kept]


def test_no_decimation_and_missing_keys(tmp_path: Path) -> None:
    path = tmp_path / "m.rrd"

    def sparse_row(t_s: float, k: int) -> dict[str, float]:
        row = {"t_s": t_s, "h_m": 100.0 + t_s, "my key": 2.0}
        if round(t_s * 10) % 2:
            row["v_mps"] = 25.0  # present in every other row only
        return row

    fly(RerunSink("save", path, decimate_hz=None, chunk_rows=3), ("x",), 10, 0.1, sparse_row)
    temporal, _ = read_rrd(path)
    assert len(temporal["/x/altitude/h_m"]["t_ns"]) == 10
    assert temporal["/x/airspeed/v_mps"]["t_ns"] == [round(i * 0.1 * 1e9) for i in range(1, 10, 2)]
    assert len(temporal["/x/other/my_key"]["t_ns"]) == 10
    assert len(temporal["/x/world/aircraft"]["t_ns"]) == 10
    # No command, no wind in the rows: no ghost, no arrow, no other series.
    assert not {"/x/world/h_ref", "/x/world/wind", "/x/altitude/h_ref_m",
                "/truth/altitude/h_ref_m"} & set(temporal)


def test_events_outside_a_flight_and_bad_levels(tmp_path: Path) -> None:
    path = tmp_path / "e.rrd"
    sink = RerunSink("save", path)
    sink.log_event(0.0, "mission loaded", "debug")
    with pytest.raises(ValueError, match="event level"):
        sink.log_event(0.0, "?", "loud")
    sink.close()
    temporal, _ = read_rrd(path)
    assert temporal["/events"]["TextLog:text"] == [["mission loaded"]]
    assert temporal["/events"]["TextLog:level"] == [["DEBUG"]]


def test_bad_input_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="mode"):
        RerunSink("file", tmp_path / "x.rrd")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="needs url_or_path"):
        RerunSink("save")
    with pytest.raises(ValueError, match="no directory"):
        RerunSink("save", tmp_path / "missing" / "x.rrd")
    with pytest.raises(ValueError, match="rerun\\+http://"):
        RerunSink("connect", "http://localhost:9876")
    with pytest.raises(ValueError, match="decimate_hz"):
        RerunSink("save", tmp_path / "x.rrd", decimate_hz=0.0)
    with pytest.raises(ValueError, match="chunk_rows"):
        RerunSink("save", tmp_path / "x.rrd", chunk_rows=0)

    sink = RerunSink("save", tmp_path / "x.rrd")
    with pytest.raises(RuntimeError, match="before begin"):
        sink.log_tick({"t_s": 0.0})
    sink.begin("cndi+eso", {})
    with pytest.raises(RuntimeError, match="end\\(\\) first"):
        sink.begin("other", {})
    with pytest.raises(ValueError, match="t_s"):
        sink.log_tick({"h_m": 1.0})
    sink.log_tick({"t_s": 1.0})
    with pytest.raises(ValueError, match="must not decrease"):
        sink.log_tick({"t_s": 0.5})
    sink.end()
    with pytest.raises(ValueError, match="distinct name"):
        sink.begin("cndi_eso", {})  # same subtree as cndi+eso
    with pytest.raises(ValueError, match="/truth"):
        sink.begin("truth", {})  # the shared series' subtree
    sink.close()
    sink.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        sink.begin("late", {})


def test_navigation_geometry_in_the_3d_view(tmp_path: Path) -> None:
    """A navigating flight's waypoints, acceptance and loiter circles: static, under world/."""
    path = tmp_path / "nav.rrd"
    sink = RerunSink("save", path, decimate_hz=None)
    sink.begin("a", {"mission": "nav"})
    sink.log_navigation([(0, 600.0, 0.0, 100.0, 90.0, "waypoint"),
                         (1, 0.0, 110.0, 130.0, 110.0, "loiter_unlim")],
                        [(0.0, 110.0, 130.0, -110.0)])
    sink.log_tick(synthetic_row(0.0, 0))
    sink.end()
    sink.close()
    _, static = read_rrd(path)
    items = static["/a/world/nav/items"]["Points3D:positions"]
    np.testing.assert_allclose(items, [[0.0, 600.0, 100.0], [110.0, 0.0, 130.0]])  # ENU
    ring = np.array(static["/a/world/nav/acceptance"]["LineStrips3D:strips"][0])
    np.testing.assert_allclose(np.hypot(ring[:, 0] - 0.0, ring[:, 1] - 600.0), 90.0, rtol=1e-6)
    loiter = np.array(static["/a/world/nav/loiter"]["LineStrips3D:strips"][0])
    np.testing.assert_allclose(np.hypot(loiter[:, 0] - 110.0, loiter[:, 1]), 110.0, rtol=1e-6)
    assert np.all(loiter[:, 2] == 130.0)
