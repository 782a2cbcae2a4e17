"""Mission upload and download time against link loss (issue 31, item 5).

The bridge and a ground station (``tests/lossy_link.py``) in simulated time:
a 20-item mission is uploaded and then downloaded over a link that loses
``loss`` of the messages each way (and duplicates and holds back a third as
many; 20-30 ms one-way delay), for each loss rate and ``--seeds`` seeds.  The
figures are medians over the seeds (and the worst seed):

* ``messages``: mission-protocol messages both ways (as sent, lost ones
  included) from the first MISSION_COUNT / MISSION_REQUEST_LIST to the end;
* ``link_s``: simulated seconds until the ground station had its final answer;
* ``gcs_resends_per_item``: messages the ground station sent again on a timeout;
* ``vehicle_rerequests_per_item`` (upload): MISSION_REQUEST_INTs the vehicle
  sent again for an item it had asked for already;
* ``completed``: runs that ended with the mission accepted / downloaded whole.

The ground station times out as the protocol recommends (1.5 s, 0.25 s for a
download item) and tries 20 times (``--gcs-retries``); the vehicle uses the
bridge's configuration (``--vehicle-timeout``, ``--vehicle-retries`` to measure
others, e.g. the 2 s / 5 tries before issue 31).  Nothing here depends on the
machine's speed: every figure is in simulated time or messages.

    python benchmarks/bench_mission_loss.py [--seeds 20] [--items 20]
"""

from __future__ import annotations

import argparse
import logging
import math
import statistics
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from _common import emit, load_average, say
from lossy_link import LossyRig, Op, Station, WireItem, lossy

from mavlink_bridge import BridgeConfig
from mavlink_bridge.mission import M

LOSSES = (0.0, 0.1, 0.2, 0.3, 0.4)
HOME_LAT_DEG, HOME_LON_DEG = 47.397742, 8.545594


def mission(n: int) -> list[WireItem]:
    """``n`` waypoints north of home, 100 m above it."""
    return [WireItem(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                     (0.0, 0.0, 0.0, 0.0), round((HOME_LAT_DEG + 0.001 * (i + 1)) * 1e7),
                     round(HOME_LON_DEG * 1e7), 100.0) for i in range(n)]


def _vehicle_messages(st: Station, op: Op) -> list[Any]:
    assert op.ended_s is not None
    return [m for t, m in st.heard if op.started_s <= t <= op.ended_s]


def one_run(loss: float, seed: int, n: int, cfg: BridgeConfig, gcs_retries: int
            ) -> dict[str, dict[str, float]]:
    """Upload then download ``n`` items at ``loss``; the figures of each."""
    rig = LossyRig(config=cfg)
    try:
        st = rig.station("A", up=lossy(loss), down=lossy(loss), seed=seed, retries=gcs_retries)
        items = mission(n)
        up = rig.finish(st.client.upload(items, rig.now_s), "upload", limit_s=600.0)
        heard = _vehicle_messages(st, up)
        requests = [m.seq for m in heard if m.get_type() == "MISSION_REQUEST_INT"]
        out = {"upload": {
            "messages": up.sent + len(heard),
            "link_s": (up.ended_s or math.nan) - up.started_s,
            "gcs_resends_per_item": up.resends / n,
            "vehicle_rerequests_per_item": (len(requests) - len(set(requests))) / n,
            "completed": float(up.result == M.MAV_MISSION_ACCEPTED),
        }}
        down = rig.finish(st.client.download(rig.now_s), "download", limit_s=600.0)
        out["download"] = {
            "messages": down.sent + len(_vehicle_messages(st, down)),
            "link_s": (down.ended_s or math.nan) - down.started_s,
            "gcs_resends_per_item": down.resends / n,
            "completed": float(down.result == M.MAV_MISSION_ACCEPTED
                               and [WireItem.of(m) for m in down.items] == items),
        }
        return out
    finally:
        rig.close()


def summarise(runs: list[dict[str, float]]) -> dict[str, Any]:
    """Median and worst of each figure over the seeds; ``completed`` as a count."""
    out: dict[str, Any] = {}
    for key in runs[0]:
        values = [r[key] for r in runs]
        if key == "completed":
            out[key] = f"{int(sum(values))}/{len(values)}"
        else:
            out[key] = {"median": round(statistics.median(values), 3),
                        "max": round(max(values), 3)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="runs per loss rate (seeds 1..N)")
    ap.add_argument("--items", type=int, default=20, help="mission items")
    ap.add_argument("--gcs-retries", type=int, default=20)
    ap.add_argument("--vehicle-timeout", type=float, default=BridgeConfig().mission_timeout_s,
                    help="the bridge's mission_timeout_s (s)")
    ap.add_argument("--vehicle-retries", type=int, default=BridgeConfig().mission_retries,
                    help="the bridge's mission_retries")
    args = ap.parse_args()
    logging.getLogger("mavlink_bridge").setLevel(logging.ERROR)  # its WARNING STATUSTEXTs
    cfg = BridgeConfig(mission_timeout_s=args.vehicle_timeout,
                       mission_retries=args.vehicle_retries)
    load = load_average()
    figures: dict[str, Any] = {}
    say(f"{'loss':>5} {'op':>8} {'messages':>9} {'link s':>7} {'gcs resend/item':>15} "
        f"{'veh re-req/item':>15} {'completed':>9}")
    for loss in LOSSES:
        runs = [one_run(loss, seed, args.items, cfg, args.gcs_retries)
                for seed in range(1, args.seeds + 1)]
        row = {op: summarise([r[op] for r in runs]) for op in ("upload", "download")}
        figures[f"loss_{round(loss * 100)}pct"] = row
        for op, f in row.items():
            rereq = f.get("vehicle_rerequests_per_item", {}).get("median", float("nan"))
            say(f"{loss:5.0%} {op:>8} {f['messages']['median']:9.1f} {f['link_s']['median']:7.2f} "
                f"{f['gcs_resends_per_item']['median']:15.3f} {rereq:15.3f} "
                f"{f['completed']:>9}")
    emit("bench_mission_loss",
         f"{args.items}-item mission upload then download over a seeded lossy link (drop = loss "
         "each way, duplicate and hold back loss/3, 20-30 ms delay), medians over seeds 1.."
         f"{args.seeds}; simulated time, so independent of the machine",
         {"items": args.items, "seeds": args.seeds, "gcs_retries": args.gcs_retries,
          "vehicle_timeout_s": cfg.mission_timeout_s, "vehicle_retries": cfg.mission_retries,
          "by_loss": figures},
         load, "python benchmarks/bench_mission_loss.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
