"""The batch runner: worker processes give what one process gives, in order; the progress
line shows on a terminal only."""

from __future__ import annotations

import io
import json
import time
from pathlib import Path
from typing import Any

import pytest

from autopilot import controllers
from autopilot.app.cli import main
from autopilot.output.batch import Progress, default_jobs, run_batch
from autopilot.output.progress import ProgressLine

REPO = Path(__file__).resolve().parents[1]
#: Depend on the host's speed only, never asserted.
WALL_FIELDS = {"wall_time_s", "x_realtime", "code_version"}


def _short(tmp_path: Path, duration_s: float = 1.2) -> Path:
    text = (REPO / "missions" / "paper.toml").read_text(encoding="utf-8")
    text = text.replace("duration_s = 65.0", f"duration_s = {duration_s}")
    text = text.replace("at_s = 15.0", "at_s = 0.5").replace("at_s = 35.0", "at_s = 0.9")
    p = tmp_path / "short.toml"
    p.write_text(text, encoding="utf-8")
    return p


def _summary(path: Path) -> dict[str, Any]:
    s = json.loads(path.read_text(encoding="utf-8"))
    return {k: v for k, v in s.items() if k not in WALL_FIELDS}


def test_parallel_controller_all_writes_what_a_serial_run_writes(tmp_path: Path) -> None:
    m = _short(tmp_path)
    par, ser = tmp_path / "par", tmp_path / "ser"
    assert main(["fly", str(m), "--controller", "all", "--out", str(par), "--jobs", "2"]) == 0
    assert main(["fly", str(m), "--controller", "all", "--out", str(ser), "--jobs", "1"]) == 0
    names = controllers.names()
    assert len(names) >= 4
    for c in names:
        a = (par / c / "timeseries.csv").read_bytes()
        assert a == (ser / c / "timeseries.csv").read_bytes(), c
        assert a.count(b"\n") == 1 + 120 + 1  # header, 100 Hz over 1.2 s and both ends
        assert _summary(par / c / "summary.json") == _summary(ser / c / "summary.json")
    assert (par / "comparison.md").read_bytes() == (ser / "comparison.md").read_bytes()
    import matplotlib.image as mpimg

    from autopilot.output.report import FIGURES

    for f, _, _ in FIGURES:  # --jobs 2 draws half of them in a child process: same pixels
        assert (par / f).stat().st_size > 1000 and (ser / f).stat().st_size > 1000
        px, sx = mpimg.imread(par / f), mpimg.imread(ser / f)
        assert px.shape == sx.shape and (px == sx).all(), f


def test_parallel_parquet(tmp_path: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    m = _short(tmp_path, 0.5)
    out = tmp_path / "o"
    assert main(["fly", str(m), "--controller", "all", "--out", str(out), "--no-plots",
                 "--format", "parquet", "--every-tick"]) == 0
    for c in controllers.names():
        t = pq.read_table(out / c / "timeseries.parquet")
        assert t.num_rows == 501 and t.column_names[0] == "t_s"
        assert not (out / c / "timeseries.csv").exists()


def _square(x: int, progress: Progress | None) -> int:
    if progress is not None:
        progress(0.5)
    if x == 3:
        time.sleep(0.3)  # finishes last: results still come back in order
    return x * x


def _fails(x: int, progress: Progress | None) -> int:
    if x == 2:
        raise RuntimeError(f"item {x} failed")
    return x


@pytest.mark.parametrize("jobs", [1, 2])
def test_results_and_done_calls_come_in_order(jobs: int) -> None:
    done: list[int] = []
    seen: set[int] = set()
    out = run_batch(_square, [3, 1, 2, 0], jobs=jobs,
                    progress=lambda i, f: seen.add(i), done=lambda i, r: done.append(i))
    assert out == [9, 1, 4, 0]
    assert done == [0, 1, 2, 3]
    assert seen == {0, 1, 2, 3}


def _started(x: int, progress: Progress | None) -> tuple[int, float]:
    t = time.time()  # (one clock for every process)
    time.sleep(0.3)
    return x, t


def test_order_says_which_items_start_first_and_results_stay_in_index_order() -> None:
    done: list[int] = []
    out = run_batch(_started, [0, 1, 2, 3], jobs=2, order=[3, 2, 1, 0],
                    done=lambda i, r: done.append(i))
    assert [x for x, _ in out] == [0, 1, 2, 3] and done == [0, 1, 2, 3]
    start = {x: t for x, t in out}
    assert max(start[3], start[2]) < min(start[1], start[0])
    with pytest.raises(ValueError, match="permutation"):
        run_batch(_square, [1, 2], jobs=2, order=[0, 0])


def test_controller_all_starts_the_flights_whose_tick_is_not_compiled_whole_first() -> None:
    from autopilot.app.cli import _longest_first

    names = list(controllers.names())
    order = _longest_first(names)
    slow = [i for i in range(len(names)) if not controllers.get(names[i]).compiled_tick]
    assert "tecs" in [names[i] for i in slow] and len(slow) < len(names)
    assert order[:len(slow)] == slow and sorted(order) == list(range(len(names)))


@pytest.mark.parametrize("jobs", [1, 2])
def test_an_exception_of_an_item_is_raised(jobs: int) -> None:
    with pytest.raises(RuntimeError, match="item 2 failed"):
        run_batch(_fails, [0, 1, 2, 3], jobs=jobs)


def test_bad_jobs() -> None:
    with pytest.raises(ValueError, match="jobs"):
        run_batch(_square, [1], jobs=0)
    assert 1 <= default_jobs(4) <= 4 and default_jobs(1) == 1


def test_bad_jobs_on_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    out = tmp_path / "o"
    assert main(["fly", str(_short(tmp_path)), "--out", str(out), "--jobs", "0"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == "flywing: --jobs must be an integer ≥ 1, got 0"
    assert "Traceback" not in err
    assert not out.exists()


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_line_on_a_terminal_only(monkeypatch: pytest.MonkeyPatch) -> None:
    import autopilot.output.progress as progress

    monkeypatch.setattr(progress, "SHOW_AFTER_S", 0.0)
    monkeypatch.setattr(progress, "REDRAW_EVERY_S", 0.0)
    tty, pipe = _Tty(), io.StringIO()
    for stream in (tty, pipe):
        line = ProgressLine("paper", [65.0, 65.0], stream=stream)
        line.t0 -= 2.0  # two seconds of wall time so far
        line.update(0, 1.0)
        line.update(1, 0.5)
        line.close()
    assert pipe.getvalue() == ""
    text = tty.getvalue()
    # 97.5 simulated seconds in 2 s: 49× real time, 32.5 s left to simulate → 0.7 s
    assert "1/2 flights" in text and "97.5 of 130.0 s simulated" in text
    assert "49× real time" in text and "0.7 s left" in text
    assert text.endswith("\r")  # cleared at the end


def test_progress_text_for_one_flight() -> None:
    line = ProgressLine("paper / ccntsm-hsmo", [65.0], stream=io.StringIO())
    line.update(0, 0.2)
    assert line.text(1.0) == ("paper / ccntsm-hsmo: 13.0 of 65.0 s simulated, 13× real time, "
                              "4.0 s left")
