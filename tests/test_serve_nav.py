"""A pymavlink ground station sends the served JSBSim wing somewhere, over real UDP on loopback.

The server (``flywing serve``'s :class:`~autopilot.app.serve.Server`: the real
flight, controller, navigator and bridge) is stepped in the test's own thread,
as fast as it computes; the ground station is a pymavlink connection that
sends a GCS HEARTBEAT every simulated second unless told to fall silent.  The
evidence is what the ground station receives: COMMAND_ACKs, HEARTBEAT modes
(decoded by pymavlink as MAVProxy does), STATUSTEXTs and the position reports
(GLOBAL_POSITION_INT), whose distances are computed here on the sphere
(haversine), independently of the vehicle's flat-earth navigation frame.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from pymavlink import mavutil

from autopilot.app.serve import Server

M = mavutil.mavlink
EARTH_R_M = 6_371_000.0  # any sphere radius within 0.5 % gives the same verdicts here


def _haversine_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    p1, p2 = math.radians(lat1), math.radians(lat2)
    dp, dl = p2 - p1, math.radians(lon2 - lon1)
    a = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * EARTH_R_M * math.asin(math.sqrt(a))


def _offset(lat: float, lon: float, north_m: float, east_m: float) -> tuple[float, float]:
    """The point north_m/east_m from lat/lon (deg), on the sphere (small offsets)."""
    return (lat + math.degrees(north_m / EARTH_R_M),
            lon + math.degrees(east_m / (EARTH_R_M * math.cos(math.radians(lat)))))


class Rig:
    """The served flight plus a pymavlink ground station, stepped together."""

    def __init__(self, fs_timeout_s: float = 5.0) -> None:
        # the rig's ground station beats on simulated time: so does the failsafe's clock
        self.srv = Server(None, ["udpin:127.0.0.1:0"], "ccntsm-hsmo",
                          gcs_timeout_s=fs_timeout_s, link_clock="simulated")
        port = self.srv.bridge.local_addresses[0][1]
        self.gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255,
                                              source_component=190, dialect="common")
        self.heartbeats = True
        self._next_hb_s = 0.0
        self.texts: list[tuple[float, str]] = []  # (t, STATUSTEXT)
        self._chunks: dict[int, str] = {}
        self.track: list[tuple[float, float, float, float]] = []  # t, lat, lon, alt MSL
        self.modes: list[tuple[float, str]] = []  # HEARTBEAT mode as pymavlink names it
        self.acks: list[Any] = []
        self.mission_msgs: list[Any] = []  # MISSION_REQUEST_INT and MISSION_ACK
        self.home: tuple[float, float] | None = None
        self.figures: dict[str, float] = {}  # what a test measured (printed by __main__)

    @property
    def t_s(self) -> float:
        return self.srv.flight.t_s

    def run(self, sim_s: float, until: Callable[[], bool] | None = None) -> bool:
        """Step ``sim_s`` simulated seconds, or until ``until()`` holds (checked per message)."""
        end = self.t_s + sim_s
        while self.t_s < end:
            if self.heartbeats and self.t_s >= self._next_hb_s:
                self.gcs.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._next_hb_s = self.t_s + 1.0
            assert self.srv.step(), f"the flight diverged: {self.srv.flight.diverged}"
            got = False
            while (m := self.gcs.recv_match(blocking=False)) is not None:
                got |= self._keep(m)
            if got and until is not None and until():
                return True
        return until is None

    def _keep(self, m: Any) -> bool:
        kind = m.get_type()
        t = self.t_s
        if kind == "GLOBAL_POSITION_INT":
            self.track.append((t, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3))
        elif kind == "HOME_POSITION":
            self.home = (m.latitude * 1e-7, m.longitude * 1e-7)
        elif kind == "HEARTBEAT":
            self.modes.append((t, mavutil.mode_string_v10(m)))
        elif kind == "STATUSTEXT":  # chunks (id > 0) joined
            if m.id == 0:
                self.texts.append((t, m.text))
            else:
                self._chunks[m.id] = self._chunks.get(m.id, "") + m.text
                if len(m.text) < 50:
                    self.texts.append((t, self._chunks.pop(m.id)))
        elif kind == "COMMAND_ACK":
            self.acks.append(m)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_ACK"):
            self.mission_msgs.append(m)
        else:
            return False
        return True

    def command_int(self, command: int, frame: int, params: tuple[float, float, float, float],
                    lat: float, lon: float, alt: float) -> Any:
        self.gcs.mav.command_int_send(1, 1, frame, command, 0, 0, *params, round(lat * 1e7),
                                      round(lon * 1e7), alt)
        return self.ack_of(command)

    def command(self, command: int, *params: float) -> Any:
        p = [*params, *[0.0] * (7 - len(params))]
        self.gcs.mav.command_long_send(1, 1, command, 0, *p)
        return self.ack_of(command)

    def ack_of(self, command: int) -> Any:
        n = len(self.acks)
        assert self.run(1.0, lambda: any(a.command == command for a in self.acks[n:])), \
            f"no COMMAND_ACK for {command} within 1 s"
        return next(a for a in self.acks[n:] if a.command == command)

    def mode(self) -> str:
        return self.modes[-1][1] if self.modes else ""

    def distance_to(self, lat: float, lon: float) -> float:
        _, la, lo, _ = self.track[-1]
        return _haversine_m(la, lo, lat, lon)

    def own_distance_to(self, lat: float, lon: float) -> float:
        m = self.srv.flight.measurement
        return _haversine_m(math.degrees(m.lat_rad), math.degrees(m.lon_rad), lat, lon)

    def close(self) -> None:
        self.srv.close()
        self.gcs.close()


@pytest.fixture
def rig() -> Iterator[Rig]:
    r = Rig()
    assert r.run(5.0, lambda: r.home is not None and bool(r.track) and bool(r.modes))
    yield r
    r.close()


def test_reposition_1500_m_then_loiter_then_rtl(rig: Rig) -> None:
    assert rig.home is not None
    home_lat, home_lon = rig.home
    assert rig.mode() == "GUIDED"
    radius_m = rig.srv.flight.navigator.params.loiter_radius_m  # WP_LOITER_RAD (110 m)
    _, lat0, lon0, alt0 = rig.track[-1]
    # 1.5 km east of where it is (it flies north): a turn, then a straight run
    lat_t, lon_t = _offset(lat0, lon0, 0.0, 1500.0)
    alt_t = alt0 + 20.0
    ack = rig.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_INT,
                          (-1.0, 1.0, 0.0, math.nan), lat_t, lon_t, alt_t)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert any("then loiter" in text for _, text in rig.texts[-5:]) or rig.run(
        0.5, lambda: any("then loiter" in text for _, text in rig.texts))
    d0 = rig.distance_to(lat_t, lon_t)
    assert d0 == pytest.approx(1500.0, abs=30.0)
    # reaches the circle: 1.5 km at 25 m/s is 60 s; bounded at 100 s
    assert rig.run(100.0, lambda: rig.distance_to(lat_t, lon_t) < radius_m + 20.0), \
        f"not near the point after 100 s: {rig.distance_to(lat_t, lon_t):.0f} m"
    t_arrive = rig.t_s
    assert rig.mode() == "GUIDED"
    # loiters: after the entry, the distance to the point stays at the radius (most of a lap,
    # 2πR/V ≈ 28 s)
    rig.run(28.0)
    lap = [(t, _haversine_m(la, lo, lat_t, lon_t), h) for t, la, lo, h in rig.track
           if t > t_arrive + 10.0]
    assert lap[-1][0] - lap[0][0] > 15.0
    errors = [abs(d - radius_m) for _, d, _ in lap]
    rig.figures.update(arrive_s=t_arrive, loiter_err_max_m=max(errors),
                       loiter_err_rms_m=math.sqrt(sum(e * e for e in errors) / len(errors)),
                       loiter_alt_err_max_m=max(abs(h - alt_t) for _, _, h in lap))
    assert max(errors) < 15.0, f"radius error up to {max(errors):.1f} m (R = {radius_m} m)"
    assert sum(e * e for e in errors) / len(errors) < 8.0 ** 2
    assert all(abs(h - alt_t) < 2.0 for _, _, h in lap), "the altitude of the go-to is held"

    ack = rig.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert rig.run(2.0, lambda: rig.mode() == "RTL")
    d_start = rig.distance_to(home_lat, home_lon)
    assert d_start > 1300.0
    assert rig.run(110.0, lambda: rig.distance_to(home_lat, home_lon) < radius_m + 20.0), \
        f"not back over home after 110 s: {rig.distance_to(home_lat, home_lon):.0f} m"
    rig.run(8.0)
    d_end = [_haversine_m(la, lo, home_lat, home_lon) for t, la, lo, _ in rig.track
             if t > rig.t_s - 7.0]
    assert max(d_end) < radius_m + 30.0, "it stays over home (loitering)"
    rig.figures.update(rtl_from_m=d_start, home_dist_max_m=max(d_end), t_end_s=rig.t_s)
    assert rig.mode() == "RTL"


def test_link_loss_failsafe_then_control_back() -> None:
    r = Rig(fs_timeout_s=5.0)
    try:
        assert r.run(3.0, lambda: r.home is not None and bool(r.modes))
        assert r.home is not None
        home_lat, home_lon = r.home
        r.run(8.0)  # flying north, away from home, with the link fine
        assert r.mode() == "GUIDED" and not r.srv.bridge.gcs_link_lost
        r.heartbeats = False
        t_last_hb = r._next_hb_s - 1.0
        assert r.run(7.0, lambda: r.mode() == "RTL"), "no RTL within 7 s of silence"
        lost = [t for t, text in r.texts if text.startswith("GCS link lost")]
        assert lost, r.texts
        # RTL within the timeout: announced 5 s after the last heartbeat (+ one bridge tick)
        assert 5.0 <= lost[0] - t_last_hb <= 5.0 + 0.02
        # the ground station hears nothing now either (the bridge forgets a silent udpin peer
        # after 10 s): judge the flight by the vehicle's own position
        d0 = r.own_distance_to(home_lat, home_lon)
        r.run(25.0)  # a half turn (about 13 s at 35 deg of bank), then straight back
        assert r.own_distance_to(home_lat, home_lon) < d0 - 150.0, "it turns back towards home"
        assert r.srv.flight.navigator.mode == "RTL"
        r.heartbeats = True
        assert r.run(2.0, lambda: any(text.startswith("GCS link back") for _, text in r.texts))
        assert r.mode() == "RTL"  # as ArduPlane: stays in RTL until a mode is commanded
        ack = r.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert r.run(2.0, lambda: r.mode() == "LOITER")
        assert r.srv.bridge.counters.failsafes == 1
    finally:
        r.close()


def _more_than(items: list[Any], k: int) -> Callable[[], bool]:
    return lambda: len(items) > k


def _upload(r: Rig, items: list[tuple[int, int, float, float, float, float, float, float]]
            ) -> tuple[int, str]:
    """Upload (frame, command, p1, p2, p3, lat, lon, alt) items: the MISSION_ACK type and the
    STATUSTEXTs that followed (joined)."""
    n0 = len(r.texts)
    r.gcs.mav.mission_count_send(1, 1, len(items))
    for _ in range(len(items) + 1):
        k = len(r.mission_msgs)
        assert r.run(1.0, _more_than(r.mission_msgs, k)), \
            "no MISSION_REQUEST_INT or MISSION_ACK within 1 s"
        m = r.mission_msgs[k]
        if m.get_type() == "MISSION_ACK":
            r.run(0.1)
            return int(m.type), " | ".join(t for _, t in r.texts[n0:])
        frame, cmd, p1, p2, p3, lat, lon, alt = items[m.seq]
        r.gcs.mav.mission_item_int_send(1, 1, m.seq, frame, cmd, 0, 1, p1, p2, p3, 0.0,
                                        round(lat * 1e7), round(lon * 1e7), alt)
    raise AssertionError("the upload did not end")


def test_bad_uploads_are_refused_by_the_real_vehicle_and_the_mission_kept(rig: Rig) -> None:
    assert rig.home is not None
    lat0, lon0 = rig.home
    nav = rig.srv.flight.navigator
    rel, wp = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT
    a = _offset(lat0, lon0, 800.0, 0.0)
    b = _offset(lat0, lon0, 800.0, 400.0)
    good = [(rel, wp, 0.0, 0.0, 0.0, *a, 100.0), (rel, wp, 0.0, 0.0, 0.0, *b, 100.0)]
    assert _upload(rig, good)[0] == M.MAV_MISSION_ACCEPTED
    kept = nav.mission
    assert len(kept) == 2 and kept[0].north_m == pytest.approx(800.0, abs=1.0)
    far = _offset(lat0, lon0, 60_000.0, 0.0)
    for items, code, text in [
        ([good[0], (rel, wp, 0.0, 0.0, 0.0, *b, 4000.0)], M.MAV_MISSION_INVALID_PARAM7,
         "item 1"),  # above the envelope's ceiling
        ([(rel, wp, 0.0, 0.0, 0.0, *far, 100.0)], M.MAV_MISSION_INVALID_PARAM5_X,
         "beyond the 50000 m limit"),
        ([good[0], (M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 0.0, 80.0, -1.0, 0.0, 0.0,
                    0.0)], M.MAV_MISSION_INVALID_PARAM2, "item 1"),  # 80 m/s: too fast
    ]:
        result, texts = _upload(rig, items)
        assert result == code, texts
        assert text in texts and "previous mission kept" in texts, texts
        assert nav.mission == kept
    assert rig.srv.step()  # and it flies on


if __name__ == "__main__":  # PYTHONPATH=.:tests python tests/test_serve_nav.py: the figures
    r = Rig()
    try:
        assert r.run(5.0, lambda: r.home is not None and bool(r.track) and bool(r.modes))
        test_reposition_1500_m_then_loiter_then_rtl(r)
        print({k: round(v, 2) for k, v in r.figures.items()})
    finally:
        r.close()
