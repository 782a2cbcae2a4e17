"""Cost per logged row of the ULog writer against the CSV writer and no file at all
(issue #30: ≤ 1 µs a row at the tick), measured in one run on the same rows.

    python benchmarks/bench_ulog.py [--rows 200000] [--repeats 3]

The rows are the paper flight's own schema (59 columns) filled with random values and fed
as a burst hands them over (write_array, 4096 rows a call); each writer's time is the best
of ``--repeats``, divided by the rows.  The CSV writer runs on this thread (no write-behind).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import autopilot  # noqa: E402
from autopilot.flight.loop import Flight  # noqa: E402
from autopilot.mission.mission import load_mission  # noqa: E402
from autopilot.output.rowlog import CsvBlockWriter  # noqa: E402
from autopilot.output.ulog import ULogWriter  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    fl = Flight(load_mission(ROOT / "missions" / "paper.toml"), "ccntsm-hsmo")
    schema = fl.schema
    rng = np.random.default_rng(0)
    rows = rng.normal(size=(args.rows, len(schema)))
    rows[:, 0] = np.arange(args.rows) * 1e-3  # t_s
    params = fl.spec.param_values(fl.config)
    best: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        makers = {
            "ulog": lambda: ULogWriter(Path(d) / "t.ulg", schema, {"mission": "bench"}, params,
                                       autopilot.__version__),
            "csv": lambda: CsvBlockWriter(Path(d) / "t.csv", schema),
        }
        for _ in range(args.repeats):
            for name, make in makers.items():
                t0 = time.perf_counter()
                w = make()
                for i in range(0, args.rows, 4096):
                    w.write_array(rows[i:i + 4096])
                w.close()
                best[name] = min(best.get(name, np.inf), time.perf_counter() - t0)
        size = {n: (Path(d) / f"t.{'ulg' if n == 'ulog' else n}").stat().st_size
                for n in makers}
    for name in makers:
        print(f"{name:5s} {1e6 * best[name] / args.rows:6.3f} µs/row  "
              f"{size[name] / args.rows:6.1f} bytes/row")
    print(f"ulog / csv: {best['ulog'] / best['csv']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
