"""Record flights for the Rerun viewer: live (spawned or connected viewer) or to an ``.rrd`` file.

Rerun is imported lazily, when a :class:`RerunSink` is constructed, so that
importing :mod:`autopilot.output.sinks` (and running without a Rerun option) never
loads it.

What a recording holds (see ``docs/rerun.md`` for the full description):

* one timeline, ``sim_time`` (a duration, simulated seconds);
* per controller ``c`` a subtree ``/<c>/``: the 3-D world under ``/<c>/world``
  (aircraft pose, trail, commanded-altitude ghost, wind arrow), one Scalars
  entity per row key under ``/<c>/<group>/<key>``, events under
  ``/<c>/events`` and the flight's metadata under ``/<c>/meta``;
* the series that every controller shares (commands, wind, faults, disturbance
  truth) once, under ``/truth/<group>/<key>``: a controller whose values differ
  gets its own copy under ``/<c>/`` (see :func:`series_path`);
* a default blueprint laid out like the paper's figures, whose plots overlay
  every controller flown over the whole flight (streamed at each begin(); saved
  once, at close()).

World frame: ENU, x east, y north, z up, metres, origin at home (altitude is
MSL).  The aircraft's body frame is FRD (x forward, y right, z down), placed
by the usual aerospace angles φ, θ, ψ (ψ = 0 north, positive east).

Cost: rows are decimated on a grid of ``decimate_hz`` and buffered; each
buffered chunk goes out with one ``send_columns`` per entity, which is about
40× cheaper per tick than one ``log`` call per entity and tick
(``benchmarks/rerun_cost.py`` prints both).
"""

from __future__ import annotations

import ipaddress
import math
import os
import re
import shutil
import sys
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Final, Literal

import numpy as np
import numpy.typing as npt

from autopilot.controllers.paper import registry as _paper
from autopilot.core import signals as sig
from autopilot.core.sink import check_level
from autopilot.output.sinks.web import (
    SERVER_MEMORY_LIMIT,
    START_TIMEOUT_S,
    WebAddress,
    WebViewer,
    reserve,
    wait_listening,
)

if TYPE_CHECKING:
    import rerun
    import rerun.blueprint

Mode = Literal["spawn", "connect", "save", "serve"]
Role = Literal["value", "command", "estimate", "truth", "flag"]

APPLICATION_ID: Final = "flywing"
TIMELINE: Final = "sim_time"
#: Span at which the flying wing is drawn (m): the Aerosonde's 2.8956 m.
WING_SPAN_M: Final = 2.8956
#: The wind arrow is the wind velocity times this (s): its length in m equals the speed in m/s.
WIND_ARROW_S: Final = 1.0
#: The 3-D view's eye, from the aircraft it follows (ENU, m): behind (south), left and above,
#: 14 m away, so that the 2.9 m wing fills about a fifth of the view's height.
_EYE_OFFSET_M: Final = (-7.0, -11.0, 5.0)
#: Where the eye looks until it has found the aircraft (ENU, m): home at a typical altitude.
_EYE_TARGET_M: Final = (0.0, 0.0, 15.0)
#: A bin tolerance, so that a tick at an exact multiple of 1/decimate_hz is not lost to rounding.
_BIN_TOLERANCE: Final = 1e-6
_FLAG_KEYS: Final = ("saturated", "guard")
_SAFE_SEGMENT = re.compile(r"[^A-Za-z0-9_\-]")
_DEFAULT_CHUNK_ROWS: Final[dict[str, int]] = {"spawn": 50, "connect": 50, "save": 500,
                                               "serve": 500}
#: Serving browsers, buffered rows also go out when this much wall time (s) has passed since
#: the last chunk: large chunks when the flight runs fast (cheap, as saving), a live view
#: within about this latency when it runs in real time.
SERVE_FLUSH_S: Final = 0.5
#: A chunk costs a fixed ~50 ``send_columns`` calls, whatever its rows (a few ms; tens of ms
#: on a loaded host): after one, the next wall-time flush waits at least this many times
#: what it took, so serving's extra chunks cost at most ~1/this of the flight's wall time
#: on any host (``benchmarks/bench_rerun_web.py``, ``sink_only``).
SERVE_FLUSH_COST_FACTOR: Final = 50.0
_RERUN_LEVEL: Final = {
    "trace": "TRACE", "debug": "DEBUG", "info": "INFO",
    "warn": "WARN", "error": "ERROR", "critical": "CRITICAL",
}


@dataclass(frozen=True, slots=True)
class _Series:
    """One plotted row key: where it goes and how it is drawn."""

    key: str
    group: str  # entity path segment under /<controller>/ (or /truth/ when shared)
    label: str  # legend label: plain text, no combining marks (the viewer's font drops them)
    role: Role
    #: The same for every controller flown (a command or a truth of the mission): logged
    #: once under /truth/, see :func:`series_path`.
    shared: bool = False
    color: tuple[int, int, int] | None = None  # a shared series' colour (default: light grey)


def _series_of(signals: Sequence[sig.Signal]) -> tuple[_Series, ...]:
    """The plotted signals of a schema (those declared with a plot), as series."""
    return tuple(
        _Series(s.name, s.plot.group, s.plot.label, s.plot.role, s.plot.shared, s.plot.color)
        for s in signals if s.plot is not None
    )


#: The colour of a shared series (a command, a truth the controllers' estimates are drawn on).
_SHARED_GREY: Final = sig.SHARED_GREY

#: Every series of the base schema and of the paper's schemes (from :mod:`autopilot.core.signals`
#: and the controllers' declarations); a controller registered later brings its own at begin().
SERIES: Final[tuple[_Series, ...]] = _series_of(
    (*sig.STATE_SIGNALS, *_paper.OBSERVER_SIGNALS, *_paper.SLIDING_SIGNALS, _paper.DET_G_SIGNAL,
     *sig.TRUTH_SIGNALS, *sig.FLAG_SIGNALS))
_BY_KEY: Final[dict[str, _Series]] = {s.key: s for s in SERIES}
#: Root of the shared series (a controller may not be called this).
SHARED_ROOT: Final = "truth"
#: A later controller's shared value equals the first's within this (relative and absolute).
_SHARED_TOLERANCE: Final = 1e-9

Corner = Literal["LeftTop", "RightTop", "LeftBottom", "RightBottom"]


@dataclass(frozen=True, slots=True)
class Plot:
    """One time-series view of the default blueprint: its title, row keys and legend corner."""

    title: str
    keys: tuple[str, ...]
    legend: Corner = "RightBottom"


#: The default blueprint's plot tabs: (tab, plots).  Legends sit in the corner where the
#: paper mission leaves the plot empty.
PLOT_TABS: Final[tuple[tuple[str, tuple[Plot, ...]], ...]] = (
    ("Fig. 2 · tracking", (
        Plot("altitude H, H_d (m)", ("h_m", "h_ref_m")),
        Plot("airspeed V, V_d (m/s)", ("v_mps", "v_ref_mps")),
        Plot("(a) altitude error e_h (m)", ("e_h_m",)),
        Plot("(b) airspeed error e_v (m/s)", ("e_v_mps",)),
    )),
    ("Fig. 3–4 · controls", (
        Plot("3(a) elevator δe (rad)", ("elevator_cmd_rad",)),
        Plot("3(b) engine throttle δT", ("throttle_pos",)),
        Plot("4 throttle command δt", ("throttle_cmd",)),
        Plot("throttle rate dδT/dt (1/s)", ("throttle_rate_ps",)),
    )),
    ("Fig. 5 · altitude observer", (
        Plot("(a) ė_h: estimate and truth (m/s)", ("e_h_dot_hat", "e_h_dot_true"),
             legend="RightTop"),
        Plot("(b) ë_h: estimate and truth (m/s²)", ("e_h_ddot_hat", "e_h_ddot_true")),
        Plot("d³e_h/dt³: estimate and truth (m/s³)", ("e_h_dddot_hat", "e_h_dddot_true")),
    )),
    ("Fig. 6 · airspeed observer", (
        Plot("(a) ė_v: estimate and truth (m/s²)", ("e_v_dot_hat", "e_v_dot_true")),
        Plot("(b) ë_v: estimate and truth (m/s³)", ("e_v_ddot_hat", "e_v_ddot_true")),
    )),
    ("disturbance · sliding", (
        Plot("D_h: estimate and truth (m/s⁴)", ("d_h_hat", "d_h_true"), legend="LeftBottom"),
        Plot("D_v: estimate and truth (m/s⁴)", ("d_v_hat", "d_v_true"), legend="LeftBottom"),
        Plot("sliding variable s_h", ("s_h",), legend="LeftTop"),
        Plot("sliding variable s_v", ("s_v",), legend="LeftBottom"),
    )),
    ("switching · inversion", (
        Plot("switching term u_hn (m/s⁴)", ("u_hn",), legend="RightTop"),
        Plot("switching term u_vn (m/s⁴)", ("u_vn",)),
        Plot("det G of the inverted input matrix", ("det_g",)),
    )),
    ("attitude", (
        Plot("flight-path angle γ (rad)", ("gamma_rad",)),
        Plot("angle of attack α (rad)", ("alpha_rad",)),
        Plot("pitch θ (rad)", ("theta_rad",)),
        Plot("pitch rate q (rad/s)", ("q_radps",)),
    )),
    ("lateral · position", (
        Plot("roll φ, heading ψ in (−π, π] (rad)", ("phi_rad", "psi_rad")),
        Plot("aileron δa, rudder δr (rad)", ("aileron_cmd_rad", "rudder_cmd_rad")),
        Plot("position north / east (m)", ("x_n_m", "y_e_m"), legend="LeftTop"),
    )),
    ("faults · wind · flags", (
        Plot("wind (m/s)", ("wind_along_mps", "wind_n_mps", "wind_e_mps", "wind_d_mps")),
        Plot("actuator effectiveness", ("elevator_eff", "throttle_eff")),
        Plot("flags (saturated, guard)", ("saturated", "guard"), legend="RightTop"),
    )),
)



def _shade_indices() -> dict[str, int]:
    """Per key, its rank among the plot's per-controller keys of the same role (0 = first)."""
    ranks: dict[str, int] = {}
    for _, plots in PLOT_TABS:
        for plot in plots:
            seen: dict[Role, int] = {}
            for key in plot.keys:
                series = _BY_KEY.get(key)
                if series is None or series.shared:
                    continue
                ranks[key] = seen.get(series.role, 0)
                seen[series.role] = ranks[key] + 1
    return ranks


#: Several keys of one controller in one plot (γ, α, θ) get shades of its colour, in this order.
_SHADE: Final[dict[str, int]] = _shade_indices()

# Controller colours (RGB), in the order the controllers begin.
_PALETTE: Final = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40),
    (148, 103, 189), (140, 86, 75), (227, 119, 194), (23, 190, 207),
)


def series_path(controller_segment: str, key: str, *, shared: bool = True) -> str:
    """Entity path of row ``key`` for a controller.

    ``/<c>/<group>/<key>`` (keys outside the catalogue: group ``other``).  A shared key
    (commands, wind, faults, disturbance truth: the same for every controller) is
    logged once, at ``/truth/<group>/<key>``, and that path is returned; with
    ``shared=False`` the controller's own path, where its copy goes only when its
    values differ from the first controller's.
    """
    series = _BY_KEY.get(key)
    group = series.group if series is not None else "other"
    safe_key = _SAFE_SEGMENT.sub("_", key)
    if shared and series is not None and series.shared:
        return f"/{SHARED_ROOT}/{group}/{safe_key}"
    return f"/{controller_segment}/{group}/{safe_key}"


def wrap_angle(angle_rad: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Angles (rad) wrapped to (−π, π]."""
    a = np.asarray(angle_rad, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def path_segment(controller: str) -> str:
    """The entity-path segment for a controller name (characters other than A-Z a-z 0-9 _ - → _)."""
    segment = _SAFE_SEGMENT.sub("_", controller.strip())
    if not segment:
        raise ValueError(f"controller name must contain a letter or digit; got {controller!r}")
    return segment


def quaternion_enu_from_frd(
    phi_rad: npt.ArrayLike, theta_rad: npt.ArrayLike, psi_rad: npt.ArrayLike
) -> npt.NDArray[np.float64]:
    """Quaternions (x, y, z, w), shape (n, 4), turning FRD body axes into the ENU world frame.

    q = q_P ⊗ q_NED←FRD(φ, θ, ψ), where q_NED←FRD is the 3-2-1 (ψ, θ, φ) rotation and
    q_P, a half turn about (1, 1, 0)/√2, swaps north and east and flips down to up.
    """
    hp = 0.5 * np.asarray(phi_rad, dtype=np.float64)
    ht = 0.5 * np.asarray(theta_rad, dtype=np.float64)
    hs = 0.5 * np.asarray(psi_rad, dtype=np.float64)
    cp, sp, ct, st, cs, ss = np.cos(hp), np.sin(hp), np.cos(ht), np.sin(ht), np.cos(hs), np.sin(hs)
    w = cp * ct * cs + sp * st * ss
    x = sp * ct * cs - cp * st * ss
    y = cp * st * cs + sp * ct * ss
    z = cp * ct * ss - sp * st * cs
    a = math.sqrt(0.5)
    return np.stack((a * (w + z), a * (w - z), a * (y - x), -a * (x + y)), axis=-1).reshape(-1, 4)


def flying_wing_mesh(
    span_m: float = WING_SPAN_M,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint32]]:
    """Vertices (FRD body frame, m, origin near the c.g.) and triangles of a swept wing.

    A tailless swept wing with a notched trailing edge and two winglets that
    stand up (−z): from any view one can tell nose from tail and top from bottom.
    """
    h = 0.5 * span_m
    k = span_m / WING_SPAN_M
    vertices = k * np.array(
        [
            [0.40, 0.0, 0.0],  # 0 nose
            [-0.40, h / k, 0.0],  # 1 right tip, leading edge
            [-0.62, h / k, 0.0],  # 2 right tip, trailing edge
            [-0.22, 0.0, 0.0],  # 3 root trailing-edge notch
            [-0.40, -h / k, 0.0],  # 4 left tip, leading edge
            [-0.62, -h / k, 0.0],  # 5 left tip, trailing edge
            [-0.66, h / k, -0.26],  # 6 right winglet top
            [-0.66, -h / k, -0.26],  # 7 left winglet top
        ]
    )
    triangles = np.array(
        [[0, 1, 2], [0, 2, 3], [0, 5, 4], [0, 3, 5], [1, 2, 6], [4, 5, 7]], dtype=np.uint32
    )
    return vertices, triangles


def _outline(vertices: npt.NDArray[np.float64]) -> list[npt.NDArray[np.float64]]:
    return [vertices[[0, 1, 2, 3, 5, 4, 0]], vertices[[1, 6, 2]], vertices[[4, 7, 5]]]


def _lighter(rgb: tuple[int, int, int], amount: float) -> tuple[int, int, int]:
    r, g, b = (round(c + (255 - c) * amount) for c in rgb)
    return (r, g, b)


def _shaded(rgb: tuple[int, int, int], rank: int) -> tuple[int, int, int]:
    """The controller's colour for the ``rank``-th of its keys in a plot: as is, lighter, darker."""
    if rank == 0:
        return rgb
    if rank == 2:
        r, g, b = (round(0.55 * c) for c in rgb)
        return (r, g, b)
    return _lighter(rgb, 0.45 if rank == 1 else 0.7)


def _seconds_to_ns(t_s: npt.ArrayLike) -> npt.NDArray[np.timedelta64]:
    # Rounded to the nearest ns, as rr.set_time does (TimeColumn truncates float seconds).
    ns = np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)
    return ns.astype("timedelta64[ns]")


@dataclass(frozen=True, slots=True)
class FleetView:
    """One vehicle of a fleet in a recording that every vehicle's process writes into
    (``flywing serve --count N``): its subtree, the fleet's recording id, where its home
    is from the fleet's first home (ENU, m), and its colour's index."""

    segment: str  # the vehicle's subtree, e.g. "vehicle2": every series under it, none shared
    recording_id: str
    origin_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    index: int = 0

    def __post_init__(self) -> None:
        if path_segment(self.segment) != self.segment or self.segment == SHARED_ROOT:
            raise ValueError(f"a fleet vehicle's segment must be a plain name other than "
                             f"{SHARED_ROOT!r}, got {self.segment!r}")
        if not all(math.isfinite(v) for v in self.origin_enu_m):
            raise ValueError(f"origin_enu_m must be finite, got {self.origin_enu_m!r}")


@dataclass(slots=True)
class _Flight:
    """The state of one controller's flight inside the sink."""

    name: str
    segment: str
    color: tuple[int, int, int]
    rows: list[dict[str, float]]
    styled: set[str]
    last_bin: float = -math.inf
    last_t_s: float = -math.inf
    last_pos: tuple[float, float, float] | None = None
    logged_rows: int = 0
    #: Shared keys whose values differ from the first controller's: logged under /<c>/.
    own_shared: set[str] = field(default_factory=set)


@dataclass(slots=True)
class _SharedSeries:
    """What has been logged of one shared key, under /truth/, to compare later flights with."""

    owner: str  # the controller that logged it first
    t_chunks: list[npt.NDArray[np.int64]]
    v_chunks: list[npt.NDArray[np.float64]]
    end_ns: int = -(1 << 62)
    _t: npt.NDArray[np.int64] | None = None
    _v: npt.NDArray[np.float64] | None = None

    def append(self, t_ns: npt.NDArray[np.int64], values: npt.NDArray[np.float64]) -> None:
        self.t_chunks.append(t_ns)
        self.v_chunks.append(values)
        self.end_ns = int(t_ns[-1])
        self._t = self._v = None

    def matches(self, t_ns: npt.NDArray[np.int64], values: npt.NDArray[np.float64]) -> bool:
        """Whether every (t, value) is logged already, with the same value (within tolerance)."""
        if self._t is None or self._v is None:
            self._t, self._v = np.concatenate(self.t_chunks), np.concatenate(self.v_chunks)
        i = np.minimum(np.searchsorted(self._t, t_ns), len(self._t) - 1)
        return bool(np.array_equal(self._t[i], t_ns) and np.allclose(
            values, self._v[i], rtol=_SHARED_TOLERANCE, atol=_SHARED_TOLERANCE))


class RerunSink:
    """A :class:`~autopilot.output.sinks.base.Sink` that records flights for the Rerun viewer.

    Parameters
    ----------
    mode:
        ``"spawn"`` starts a viewer and streams to it; ``"connect"`` streams to a
        running viewer at ``url_or_path`` (default ``rerun+http://127.0.0.1:9876/proxy``);
        ``"save"`` writes an ``.rrd`` file at ``url_or_path`` (required);
        ``"serve"`` serves the recording to browsers: Rerun's gRPC server and its
        web viewer at ``url_or_path``, ``[ADDR:]PORT`` (default 127.0.0.1:9090; the
        gRPC server takes PORT + 1; see :mod:`autopilot.output.sinks.web`).  The page to
        open is :attr:`url`; :meth:`linger` keeps serving after the flight.
    decimate_hz:
        Rows are logged at most at this rate (Hz): the first row in each
        interval [k/f, (k+1)/f) of simulated time.  ``None`` logs every row.
    chunk_rows:
        Logged rows buffered before they are sent (default 50 when streaming
        to a viewer, 500 when saving or serving); larger is cheaper, smaller is
        more live.  Serving, rows also go out every :data:`SERVE_FLUSH_S` of wall
        time (or :data:`SERVE_FLUSH_COST_FACTOR` times the last chunk's own cost, if
        longer), so a flight in real time is seen live.
    """

    def __init__(
        self,
        mode: Mode,
        url_or_path: str | os.PathLike[str] | None = None,
        *,
        decimate_hz: float | None = 50.0,
        chunk_rows: int | None = None,
        fleet: FleetView | None = None,
    ) -> None:
        if mode not in _DEFAULT_CHUNK_ROWS:
            raise ValueError(f"mode must be 'spawn', 'connect', 'save' or 'serve'; got {mode!r}")
        if decimate_hz is not None and not (math.isfinite(decimate_hz) and decimate_hz > 0.0):
            raise ValueError(
                f"decimate_hz must be a positive number of Hz or None; got {decimate_hz!r}"
            )
        if chunk_rows is None:
            chunk_rows = _DEFAULT_CHUNK_ROWS[mode]
        if isinstance(chunk_rows, bool) or not isinstance(chunk_rows, int) or chunk_rows < 1:
            raise ValueError(f"chunk_rows must be an integer ≥ 1; got {chunk_rows!r}")
        path: Path | None = None
        if mode == "save":
            if url_or_path is None:
                raise ValueError("mode 'save' needs url_or_path: the .rrd file to write")
            path = Path(os.fspath(url_or_path))
            if not path.parent.is_dir():
                raise ValueError(f"cannot save the Rerun recording: no directory {path.parent}")
        if mode == "spawn" and url_or_path is not None:
            raise ValueError(f"mode 'spawn' takes no url_or_path; got {url_or_path!r}")
        if mode == "connect" and url_or_path is not None:
            url = os.fspath(url_or_path)
            if not url.startswith(("rerun://", "rerun+http://", "rerun+https://")):
                raise ValueError(
                    "a Rerun viewer URL starts with rerun://, rerun+http:// or rerun+https:// "
                    f"(for example rerun+http://127.0.0.1:9876/proxy); got {url!r}"
                )
        web_address: WebAddress | None = None
        if mode == "serve":  # both ports tried before anything starts
            web_address = reserve(WebAddress.parse(
                None if url_or_path is None else os.fspath(url_or_path)))

        import rerun as rr

        self._rr = rr
        self.mode: Mode = mode
        self.decimate_hz = decimate_hz
        self.chunk_rows = chunk_rows
        self._flush_after_s = SERVE_FLUSH_S if mode == "serve" else math.inf
        self._last_flush_s = time.monotonic()
        self._flights: dict[str, _Flight] = {}
        self._current: _Flight | None = None
        self._closed = False
        self._flags: dict[str, float] = {}
        self._shared: dict[str, _SharedSeries] = {}

        #: One vehicle of a fleet: a fixed subtree, nothing shared, no blueprint of its own
        #: (the fleet's process sends one for all), the fleet's recording id.
        self.fleet = fleet
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=(
            uuid.uuid4() if fleet is None else fleet.recording_id))
        # sim_time is the only timeline, so that recordings are reproducible.
        rec.set_log_tick_enabled(False)
        rec.set_log_time_enabled(False)
        self.web: WebViewer | None = None  #: the web viewer being served (mode "serve")
        if path is not None:
            rec.save(path)
        elif mode == "connect":
            rec.connect_grpc(None if url_or_path is None else os.fspath(url_or_path))
        elif web_address is not None:
            self.web = serve_recording(rec, web_address)
        else:
            rr.spawn(recording=rec, executable_path=viewer_executable())
        self.path = path  #: the .rrd file being written (mode "save"), else None
        self._rec = rec
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, strict=True)

    # -- the Sink interface ---------------------------------------------------------------

    def begin(self, controller: str, meta: Mapping[str, object]) -> None:
        """Start ``controller``'s flight under ``/<controller>/``; ``meta`` is shown as a table."""
        self._check_open()
        if self._current is not None:
            raise RuntimeError(
                f"begin({controller!r}) while {self._current.name!r} is still flying: "
                "call end() first"
            )
        segment = path_segment(controller) if self.fleet is None else self.fleet.segment
        if segment == SHARED_ROOT:
            raise ValueError(
                f"controller {controller!r} would take /{SHARED_ROOT}, the subtree of the "
                "series shared by all controllers: give it another name"
            )
        for flight in self._flights.values():
            if flight.segment == segment:
                raise ValueError(
                    f"controller {controller!r} would share the subtree /{segment} with "
                    f"{flight.name!r}: give each controller flown a distinct name"
                )
        color = _PALETTE[(len(self._flights) if self.fleet is None else self.fleet.index)
                         % len(_PALETTE)]
        flight = _Flight(controller, segment, color, rows=[], styled=set())
        self._flights[controller] = flight
        self._current = flight
        self._flags = {}
        self._last_flush_s = time.monotonic()  # not a chunk of one row for the setup's time
        self._log_static_world(flight)
        self._log_meta(flight, meta)
        if self.mode != "save":  # a file gets one blueprint, at close(): see docs/rerun.md
            self._send_blueprint()

    def log_tick(self, row: Mapping[str, float]) -> None:
        """Record one tick (decimated); keys outside the catalogue go to ``/<c>/other/``."""
        flight = self._current
        if flight is None:
            self._check_open()
            raise RuntimeError("log_tick() before begin(): no controller is flying")
        try:
            t_s = float(row["t_s"])
        except KeyError:
            raise ValueError("a tick row needs 't_s' (simulated time, s)") from None
        if not t_s >= flight.last_t_s:  # also refuses NaN
            raise ValueError(
                f"t_s must not decrease within a flight: {t_s!r} s after {flight.last_t_s!r} s"
            )
        flight.last_t_s = t_s
        for flag in _FLAG_KEYS:
            value = row.get(flag)
            if value is not None and value == value and value != self._flags.get(flag, 0.0):
                old = self._flags.get(flag, 0.0)
                self._flags[flag] = float(value)
                self.log_event(t_s, f"{flag} {old:g} → {float(value):g}",
                               "warn" if value else "info")
        if self.decimate_hz is not None:
            bin_index = math.floor(t_s * self.decimate_hz + _BIN_TOLERANCE)
            if bin_index <= flight.last_bin:
                return
            flight.last_bin = bin_index
        flight.rows.append(dict(row))
        if (len(flight.rows) >= self.chunk_rows
                or time.monotonic() - self._last_flush_s >= self._flush_after_s):
            self._flush(flight)

    def log_event(self, t_s: float, text: str, level: str = "info") -> None:
        """Record an event at ``t_s`` (s) under ``/<c>/events`` (``/events`` outside a flight)."""
        self._check_open()
        rr_level = _RERUN_LEVEL[check_level(level)]
        if not math.isfinite(t_s):
            raise ValueError(f"event time t_s must be finite; got {t_s!r}")
        path = "/events" if self._current is None else f"/{self._current.segment}/events"
        self._rec.set_time(TIMELINE, duration=float(t_s))
        self._rec.log(path, self._rr.TextLog(str(text), level=rr_level), strict=True)

    def end(self) -> None:
        """Send what is buffered for the current controller."""
        self._check_open()
        if self._current is None:
            raise RuntimeError("end() without begin(): no controller is flying")
        self._flush(self._current)
        self._current = None

    def close(self) -> None:
        """End a flight left open, flush, and close the viewer connection or file. Idempotent."""
        if self._closed:
            return
        if self._current is not None:
            self.end()
        if self.mode == "save":
            self._send_blueprint()
        self._rec.flush()
        self._rec.disconnect()
        if self.web is not None:
            self.web.stop()
        self._closed = True

    @property
    def url(self) -> str | None:
        """The page that shows the recording in a browser (mode "serve"), else None."""
        return None if self.web is None else self.web.address.viewer_url

    def linger(self, seconds: float | None) -> None:
        """Keep serving what was recorded, for ``seconds`` (None: until Ctrl-C).

        Flushes first, so the whole flight can be scrubbed.  Ctrl-C ends it
        quietly; a mode other than "serve" returns at once.
        """
        if self.web is None or self._closed or (seconds is not None and seconds <= 0):
            return
        if self._current is not None:
            self._flush(self._current)
        self._rec.flush()
        until = "Ctrl-C stops" if seconds is None else f"for {seconds:g} s (Ctrl-C stops)"
        print(f"flywing: the flight is over; still serving it at {self.url} {until}",
              file=sys.stderr, flush=True)
        deadline = math.inf if seconds is None else time.monotonic() + seconds
        try:
            while time.monotonic() < deadline:
                time.sleep(min(0.2, max(0.0, deadline - time.monotonic())))
        except KeyboardInterrupt:
            print("", file=sys.stderr)

    def __enter__(self) -> RerunSink:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- what is recorded -----------------------------------------------------------------

    @property
    def controllers(self) -> tuple[str, ...]:
        """The controllers begun so far, in order."""
        return tuple(self._flights)

    def logged_rows(self, controller: str) -> int:
        """How many rows of ``controller`` passed decimation (sent or buffered)."""
        flight = self._flights[controller]
        return flight.logged_rows + len(flight.rows)

    def blueprint(self) -> rerun.blueprint.Blueprint:
        """The default layout for the controllers begun so far.

        Streamed to a viewer at each begin(), so the plots grow as controllers
        fly; written once into a saved file, at close(), when all are known.
        """
        return blueprint([f.segment for f in self._flights.values()])

    # -- internals ------------------------------------------------------------------------

    def _send_blueprint(self) -> None:
        if self.fleet is None:
            self._rec.send_blueprint(self.blueprint(), make_active=True, make_default=True)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the Rerun sink is closed")

    def _log_static_world(self, flight: _Flight) -> None:
        rr = self._rr
        base = f"/{flight.segment}/world"
        vertices, triangles = flying_wing_mesh()
        log = self._rec.log
        if self.fleet is not None:  # the vehicle's home-relative world, placed in the fleet's
            log(base, rr.Transform3D(translation=self.fleet.origin_enu_m), static=True,
                strict=True)
        log(f"{base}/aircraft", rr.Mesh3D(vertex_positions=vertices, triangle_indices=triangles,
                                          albedo_factor=(*flight.color, 255),
                                          face_rendering="DoubleSided"), static=True, strict=True)
        log(f"{base}/aircraft/outline", rr.LineStrips3D(_outline(vertices), colors=(20, 20, 20),
                                                        radii=0.02), static=True, strict=True)
        log(f"{base}/trail", rr.LineStrips3D.from_fields(colors=[flight.color], radii=[0.04]),
            static=True, strict=True)
        ghost = _lighter(flight.color, 0.5)
        r = 0.25 * WING_SPAN_M
        log(f"{base}/h_ref", rr.Ellipsoids3D.from_fields(half_sizes=[(r, r, r)], colors=[ghost],
                                                         fill_mode="MajorWireframe",
                                                         line_radii=[0.02]),
            static=True, strict=True)
        log(f"{base}/h_error", rr.LineStrips3D.from_fields(colors=[ghost], radii=[0.03]),
            static=True, strict=True)
        log(f"{base}/wind", rr.Arrows3D.from_fields(colors=[(220, 220, 220)], radii=[0.05]),
            static=True, strict=True)

    def log_navigation(self, points: Sequence[tuple[int, float, float, float, float, str]],
                       circles: Sequence[tuple[float, float, float, float]]) -> None:
        """The current flight's mission in the 3-D view (static, under ``world/nav``):
        ``points`` (seq, north m, east m, altitude m, acceptance or loiter radius m, kind)
        as markers with their acceptance circles, ``circles`` (north, east, altitude,
        radius m) as the loiter circles."""
        flight = self._current
        if flight is None or not points:
            return
        rr = self._rr
        base = f"/{flight.segment}/world/nav"
        ang = np.linspace(0.0, 2.0 * np.pi, 65)

        def ring(n: float, e: float, up: float, r: float) -> npt.NDArray[np.float64]:
            return np.stack((e + r * np.sin(ang), n + r * np.cos(ang), np.full_like(ang, up)), -1)

        log = self._rec.log
        log(f"{base}/items", rr.Points3D([(e, n, up) for _s, n, e, up, _r, _k in points],
                                         radii=1.5, colors=(40, 160, 60),
                                         labels=[f"{s} {k}" for s, *_x, k in points]),
            static=True, strict=True)
        acc = [ring(n, e, up, r) for _s, n, e, up, r, k in points if k == "waypoint"]
        if acc:
            log(f"{base}/acceptance", rr.LineStrips3D(acc, colors=(40, 160, 60), radii=0.3),
                static=True, strict=True)
        if circles:
            log(f"{base}/loiter", rr.LineStrips3D([ring(n, e, up, abs(r))
                                                   for n, e, up, r in circles],
                                                  colors=(150, 80, 200), radii=0.4),
                static=True, strict=True)

    def _log_meta(self, flight: _Flight, meta: Mapping[str, object]) -> None:
        lines = [f"# {flight.name}", "", "| key | value |", "|---|---|"]
        lines += [f"| {k} | {str(v).replace('|', '/')} |" for k, v in meta.items()]
        self._rec.log(f"/{flight.segment}/meta",
                      self._rr.TextDocument("\n".join(lines), media_type="text/markdown"),
                      static=True, strict=True)

    def _style(self, path: str, key: str, flight: _Flight | None) -> None:
        """Name and colour of a series: ``flight`` None for the shared copy under /truth/."""
        series = _BY_KEY.get(key)
        label = series.label if series is not None else key
        role: Role = series.role if series is not None else "value"
        if flight is None:
            color = series.color if series is not None and series.color else _SHARED_GREY
            name, width = label, 1.5 if role == "command" else 1.0
        else:
            base = _shaded(flight.color, _SHADE.get(key, 0))
            name, color, width = f"{label} · {flight.name}", base, 1.5
            if role in ("truth", "command"):
                color, width = _lighter(base, 0.55), 1.0
        flag = role == "flag"
        self._rec.log(
            path,
            # A flag set for one sample must not be averaged away when zoomed out.
            self._rr.SeriesLines(colors=color, widths=width, names=name,
                                 interpolation_mode="StepAfter" if flag else None,
                                 aggregation_policy="Max" if flag else None),
            static=True, strict=True,
        )

    def _flush(self, flight: _Flight) -> None:
        rows = flight.rows
        if not rows:
            return
        t0 = time.monotonic()
        rr = self._rr
        send = self._rec.send_columns
        n = len(rows)
        t_s = np.fromiter((r["t_s"] for r in rows), dtype=np.float64, count=n)
        t_ns = _seconds_to_ns(t_s)
        time_all = rr.TimeColumn(TIMELINE, duration=t_ns)
        keys: dict[str, None] = {}
        for r in rows:
            keys.update(dict.fromkeys(r))
        keys.pop("t_s", None)
        for key in keys:
            present = [i for i, r in enumerate(rows) if key in r]
            try:
                values = np.array([float(rows[i][key]) for i in present], dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(
                    f"tick row value for {key!r} must be a number; got "
                    f"{next(rows[i][key] for i in present)!r}"
                ) from None
            if key == "psi_rad":  # a heading near north would jump between 0 and 2π
                values = wrap_angle(values)
            times = t_ns if len(present) == n else t_ns[present]
            series = _BY_KEY.get(key)
            if (series is not None and series.shared and key not in flight.own_shared
                    and self.fleet is None):
                keep = self._shared_part(flight, key, times.astype(np.int64), values)
                if keep is None:  # this controller's values differ: it gets its own copy
                    flight.own_shared.add(key)
                else:
                    if keep.any():
                        send(series_path(flight.segment, key), indexes=[rr.TimeColumn(
                            TIMELINE, duration=times[keep])],
                            columns=rr.Scalars.columns(scalars=values[keep]), strict=True)
                    continue
            path = series_path(flight.segment, key, shared=False)
            if key not in flight.styled:
                self._style(path, key, flight)
                flight.styled.add(key)
            column = time_all if len(present) == n else rr.TimeColumn(TIMELINE, duration=times)
            send(path, indexes=[column], columns=rr.Scalars.columns(scalars=values), strict=True)
        self._send_world(flight, rows, t_s)
        flight.logged_rows += n
        flight.rows = []
        self._last_flush_s = time.monotonic()
        if self.mode == "serve":
            self._flush_after_s = max(SERVE_FLUSH_S,
                                      SERVE_FLUSH_COST_FACTOR * (self._last_flush_s - t0))

    def _shared_part(self, flight: _Flight, key: str, t_ns: npt.NDArray[np.int64],
                     values: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_] | None:
        """Which samples of a shared key go to /truth/ (the rest are there already).

        The first controller logs them all; a later one only those past what is logged
        (a longer flight), provided the rest equal what is logged.  None: they do not.
        """
        shared = self._shared.get(key)
        if shared is None:
            shared = self._shared[key] = _SharedSeries(flight.name, [], [])
            self._style(series_path(flight.segment, key), key, None)
        if shared.owner == flight.name:
            keep = np.ones(len(t_ns), dtype=bool)
        else:
            keep = t_ns > shared.end_ns
            old = ~keep
            if old.any() and not shared.matches(t_ns[old], values[old]):
                return None
        if keep.any():
            shared.append(t_ns[keep], values[keep])
        return keep

    def _send_world(self, flight: _Flight, rows: Sequence[dict[str, float]],
                    t_s: npt.NDArray[np.float64]) -> None:
        rr = self._rr
        send = self._rec.send_columns
        idx = [i for i, r in enumerate(rows) if "h_m" in r]
        if not idx:
            return
        sub = [rows[i] for i in idx]

        def col(key: str, default: float = 0.0) -> npt.NDArray[np.float64]:
            return np.array([float(r.get(key, default)) for r in sub], dtype=np.float64)

        east, north, up = col("y_e_m"), col("x_n_m"), col("h_m")
        pos = np.stack((east, north, up), axis=-1)
        times = rr.TimeColumn(TIMELINE, duration=_seconds_to_ns(t_s[idx]))
        base = f"/{flight.segment}/world"
        quat = quaternion_enu_from_frd(col("phi_rad"), col("theta_rad"), col("psi_rad"))
        send(f"{base}/aircraft", indexes=[times],
             columns=rr.Transform3D.columns(translation=pos, quaternion=quat), strict=True)

        prev = np.empty_like(pos)
        prev[1:] = pos[:-1]
        prev[0] = pos[0] if flight.last_pos is None else flight.last_pos
        flight.last_pos = (float(pos[-1, 0]), float(pos[-1, 1]), float(pos[-1, 2]))
        segments = np.stack((prev, pos), axis=1)  # (n, 2, 3): one segment per logged tick
        send(f"{base}/trail", indexes=[times],
             columns=rr.LineStrips3D.columns(strips=segments).partition(np.ones(len(sub), int)),
             strict=True)

        has_ref = [i for i, r in enumerate(sub) if "h_ref_m" in r]
        if has_ref:
            ghost = pos[has_ref].copy()
            ghost[:, 2] = [float(sub[i]["h_ref_m"]) for i in has_ref]
            ref_times = times if len(has_ref) == len(sub) else rr.TimeColumn(
                TIMELINE, duration=_seconds_to_ns(t_s[idx][has_ref]))
            send(f"{base}/h_ref", indexes=[ref_times],
                 columns=rr.Ellipsoids3D.columns(centers=ghost), strict=True)
            error_lines = np.stack((pos[has_ref], ghost), axis=1)
            send(f"{base}/h_error", indexes=[ref_times],
                 columns=rr.LineStrips3D.columns(strips=error_lines).partition(
                     np.ones(len(has_ref), int)), strict=True)

        wind = self._wind_enu(sub)
        if wind is not None:
            send(f"{base}/wind", indexes=[times],
                 columns=rr.Arrows3D.columns(origins=pos, vectors=WIND_ARROW_S * wind),
                 strict=True)

    @staticmethod
    def _wind_enu(rows: Sequence[dict[str, float]]) -> npt.NDArray[np.float64] | None:
        """Wind velocity (ENU, m/s) per row, from wind_n/e/d, else from the headwind and ψ."""
        if any(k in rows[0] for k in ("wind_n_mps", "wind_e_mps", "wind_d_mps")):
            return np.array(
                [[r.get("wind_e_mps", 0.0), r.get("wind_n_mps", 0.0), -r.get("wind_d_mps", 0.0)]
                 for r in rows], dtype=np.float64)
        if "wind_along_mps" in rows[0]:
            # A headwind blows against the heading (track ≈ heading: no sideslip assumed).
            along = np.array([r.get("wind_along_mps", 0.0) for r in rows], dtype=np.float64)
            psi = np.array([r.get("psi_rad", 0.0) for r in rows], dtype=np.float64)
            return np.stack((-along * np.sin(psi), -along * np.cos(psi), np.zeros_like(psi)), -1)
        return None



def blueprint(segments: Sequence[str]) -> rerun.blueprint.Blueprint:
    """The default layout for the flights of ``segments`` (controllers, or a fleet's
    vehicles): a 3-D view of all, the events, and the paper's plots overlaying them."""
    import rerun as rr
    import rerun.blueprint as rrb

    world = [f"/{s}/world/**" for s in segments]
    trail_range = rrb.VisibleTimeRanges(
        timeline=TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )
    view_3d = rrb.Spatial3DView(
        origin="/",
        contents=world,
        name="3-D (ENU: x east, y north, z up, m)",
        overrides={f"/{s}/world/trail": trail_range for s in segments},
        # Tracking keeps the eye's direction and distance to the target: these put it
        # behind, left of and above the first aircraft, close enough to see it.
        eye_controls=rrb.EyeControls3D(
            position=tuple(t + o for t, o in zip(_EYE_TARGET_M, _EYE_OFFSET_M, strict=True)),
            look_target=_EYE_TARGET_M,
            tracking_entity=f"/{segments[0]}/world/aircraft" if segments else None,
        ),
    )
    events = rrb.TextLogView(
        origin="/", contents=["/events", *(f"/{s}/events" for s in segments)], name="events"
    )
    # The whole flight on the x axis, wherever the time cursor is.
    whole_flight = rrb.TimeAxis(view_range=rr.TimeRange(
        start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()))
    tabs: list[rrb.Container | rrb.View] = []
    for tab_name, plots in PLOT_TABS:
        views = [
            rrb.TimeSeriesView(
                origin="/",
                contents=_plot_contents(plot.keys, segments),
                name=plot.title,
                axis_x=whole_flight,
                plot_legend=rrb.PlotLegend(corner=plot.legend),
            )
            for plot in plots
        ]
        tabs.append(rrb.Grid(*views, grid_columns=2, name=tab_name))
    tabs.append(
        rrb.TimeSeriesView(origin="/", contents=[f"/{s}/other/**" for s in segments],
                           name="other keys", axis_x=whole_flight,
                           plot_legend=rrb.PlotLegend(corner="RightBottom"))
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(view_3d, events, row_shares=[3, 1]),
            rrb.Tabs(*tabs, active_tab=0),
            column_shares=[2, 3],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="paused"),
        auto_layout=False,
        auto_views=False,
    )


def _plot_contents(keys: Sequence[str], segments: Sequence[str]) -> list[str]:
    """Entity paths a plot shows: per controller, and a shared key once (plus own copies)."""
    paths: list[str] = []
    for key in keys:
        series = _BY_KEY.get(key)
        if series is not None and series.shared:
            paths.append(series_path("", key))
        paths += [series_path(s, key, shared=False) for s in segments]
    return paths


def serve_recording(rec: rerun.RecordingStream, address: WebAddress) -> WebViewer:
    """Serve ``rec`` over a gRPC server and the web viewer at ``address``; ValueError if not."""
    import rerun as rr

    # A browser that loaded the page from another host name than localhost sends that
    # origin; the viewer's own port is allowed from any host name the machine has.
    cors = [] if ipaddress.ip_address(address.host).is_loopback else [
        f"http://*:{address.web_port}"]
    server = rr.GrpcServerSink(address.host, address.grpc_port,
                               server_memory_limit=SERVER_MEMORY_LIMIT, cors_allow_origin=cors)
    rec.set_sinks(server)
    # The server reports a failure to listen only in a log line: look for it listening.
    if not wait_listening(address.host, address.grpc_port, START_TIMEOUT_S):
        rec.disconnect()
        raise ValueError(f"--rerun-web: Rerun's gRPC server did not start listening on "
                         f"{address.host}:{address.grpc_port}")
    web = WebViewer(address)
    try:
        web.start()
    except BaseException:
        rec.disconnect()
        raise
    return web


def viewer_executable() -> str | None:
    """The ``rerun`` viewer: on PATH, else beside this interpreter (a venv not activated)."""
    found = shutil.which("rerun")
    if found is not None:
        return found
    beside = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    return str(beside) if beside.exists() else None
