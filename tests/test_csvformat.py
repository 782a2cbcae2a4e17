"""The block writers write what the one-``%``-a-row reference writes, byte for byte.

The compiled %.9g formatter (autopilot/tick/csvformat.py) is checked against Python's own
``'%.9g' % x`` — an independent, correctly rounded implementation — on values chosen to
reach every branch: every decimal exponent the scaling covers and beyond it, short
decimals, values one ulp either side of a rounding tie, powers of ten and the 9-digit
carry (999999999.6 → 1e+09), signed zeros, subnormals, non-finite values.
"""

from __future__ import annotations

import io
import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.core.signals import Schema, _sig
from autopilot.mission.mission import load_mission
from autopilot.output.rowlog import CsvBlockWriter, PlotRows, RowBlocks
from autopilot.output.runner import CsvWriter, fly
from autopilot.tick.csvformat import BlockFormatter, python_csv

REPO = Path(__file__).resolve().parents[1]
N_COLS = 16
FMT = ",".join(["%.9g"] * N_COLS) + "\n"


def _same_as_python(values: np.ndarray) -> None:
    n = values.size // N_COLS
    block = np.ascontiguousarray(values[: n * N_COLS].reshape(n, N_COLS), dtype=np.float64)
    got = BlockFormatter(N_COLS, FMT).to_csv(block, n)
    want = python_csv(block, n, FMT)
    if got != want:
        for a, b in zip(got.decode().splitlines(), want.decode().splitlines(), strict=True):
            for u, v in zip(a.split(","), b.split(","), strict=True):
                assert u == v, f"compiled wrote {u!r}, Python writes {v!r}"
    assert got == want


def test_random_values_over_every_exponent() -> None:
    rng = np.random.default_rng(7)
    n = 200_000
    with np.errstate(over="ignore"):  # some overflow to inf: written by Python
        _same_as_python(rng.standard_normal(n) * 10.0 ** rng.integers(-330, 309, n))
    _same_as_python(rng.standard_normal(n) * 10.0 ** rng.integers(-16, 32, n))


def test_short_decimals_and_integers() -> None:
    rng = np.random.default_rng(8)
    n = 200_000
    k = rng.integers(0, 9, n)
    _same_as_python(np.round(rng.standard_normal(n) * 1e3 * 10.0**k) / 10.0**k)
    _same_as_python(rng.integers(-10**12, 10**12, n).astype(np.float64))


def test_values_next_to_rounding_ties() -> None:
    rng = np.random.default_rng(9)
    n = 100_000
    # ten significant digits ending in 5: the 9-digit rounding is a near-tie
    ties = (rng.integers(10**8, 10**9, n) * 10 + 5) * 10.0 ** rng.integers(-20, 20, n)
    _same_as_python(np.concatenate([ties, np.nextafter(ties, np.inf),
                                    np.nextafter(ties, -np.inf), -ties]))


def test_edges() -> None:
    edges = [0.0, -0.0, 1.0, -1.0, 0.5, 1.5, 2.5, 0.1, 0.2, 0.3, 1e-4, 1e-5, 9.99999999e-5,
             9.999999995e-5, 9.9999999949e-5, 1e8, 1e9, 999999999.4, 999999999.5,
             999999999.6, 123456789.0, 1234567890.0, 5e-324, 1e-310, 2.2250738585072014e-308,
             1.7976931348623157e308, 1e-14, 1e-15, 1e30, 1e31, 2.0**-16, 2.0**60,
             float("nan"), float("inf"), float("-inf"), 0.001, 25.0, 100.0]
    for p in range(-30, 31):
        edges += [10.0**p, np.nextafter(10.0**p, 0.0), np.nextafter(10.0**p, np.inf)]
    vals = np.array(edges)
    pad = (-vals.size) % N_COLS
    _same_as_python(np.concatenate([vals, np.zeros(pad)]))


def _schema(n: int) -> Schema:
    return Schema(_sig(f"c{i}", "1", "a column", "state") for i in range(n))


def test_block_writer_matches_the_reference_writer_with_partial_blocks(tmp_path: Path) -> None:
    schema = _schema(5)
    rng = np.random.default_rng(3)
    rows = [tuple(float(v) for v in r) for r in rng.standard_normal((1001, 5)) * 50.0]
    rows[17] = (float("nan"), 1.0, float("inf"), -2.0, 3.0)  # cleaned as clean_row does
    ref = io.StringIO()
    w_ref = CsvWriter(ref, schema)
    from autopilot.core.signals import clean_row

    for r in rows:
        w_ref.write(clean_row(r))
    for background in (True, False):
        p = tmp_path / f"b{background}.csv"
        w = CsvBlockWriter(p, schema, background=background, block_rows=64)
        for r in rows:
            w.write(r)
        w.close()
        assert p.read_bytes() == ref.getvalue().encode()


def test_row_blocks_hand_on_every_row_once_in_order() -> None:
    got: list[np.ndarray] = []
    blocks = RowBlocks(2, lambda b, n: got.append(b[:n].copy()), block_rows=3)
    for i in range(8):
        blocks.write((float(i), -float(i)))
    blocks.close()
    assert [len(g) for g in got] == [3, 3, 2]
    assert np.concatenate(got)[:, 0].tolist() == [float(i) for i in range(8)]


def test_plot_rows_keep_every_stride_th_row() -> None:
    p = PlotRows(3)
    for i in range(10):
        p.write((float(i), float("nan")))
    a = p.array(2)
    assert a[:, 0].tolist() == [0.0, 3.0, 6.0, 9.0] and (a[:, 1] == 0.0).all()


def test_flight_csv_is_the_reference_writers_and_parquet_holds_the_same(tmp_path: Path
                                                                        ) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    m = replace(load_mission(REPO / "missions" / "paper.toml"), duration_s=1.5)
    csv_path, pq_path = tmp_path / "t.csv", tmp_path / "t.parquet"
    r = fly(m, "ccntsm-hsmo", csv_path=csv_path, parquet_path=pq_path, plot_points=100)
    ref = io.StringIO()
    w = CsvWriter(ref, r.schema)
    for row in r.rows:
        w.write(row)
    assert csv_path.read_bytes() == ref.getvalue().encode()
    table = pq.read_table(pq_path)
    assert table.column_names == list(r.schema.names)
    assert np.array_equal(np.column_stack([table.column(n).to_numpy() for n in r.schema.names]),
                          np.array(r.rows))
    assert r.plot_rows is not None
    stride = -(-(1500 + 2) // 100)
    assert np.array_equal(r.plot_rows, np.array(r.rows[::stride]))


def test_a_row_of_the_wrong_width_is_refused() -> None:
    blocks = RowBlocks(3, lambda b, n: None, block_rows=2)
    blocks.write((1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="a row of 4 values, the block's rows have 3"):
        blocks.write((1.0, 2.0, 3.0, 4.0))


def test_rows_as_arrays_and_as_tuples_interleaved_keep_their_order_and_bytes(
        tmp_path: Path) -> None:
    """write_array (rows a burst made) between write()s: the same file, blocks and plot rows
    as every row written one by one."""
    schema = _schema(4)
    rng = np.random.default_rng(8)
    data = rng.standard_normal((700, 4)) * 30.0
    data[5, 1] = np.nan
    data[400, 3] = -np.inf
    cuts = [0, 3, 4, 70, 71, 200, 260, 263, 520, 700]  # alternate tuples and arrays
    for background in (False, True):
        one, mixed = tmp_path / f"one{background}.csv", tmp_path / f"mixed{background}.csv"
        w1 = CsvBlockWriter(one, schema, background=background, block_rows=64)
        w2 = CsvBlockWriter(mixed, schema, background=background, block_rows=64)
        p1, p2 = PlotRows(7), PlotRows(7)
        for r in data.tolist():
            w1.write(tuple(r))
            p1.write(tuple(r))
        for j, (a, b) in enumerate(itertools.pairwise(cuts)):
            if j % 2:
                w2.write_array(data[a:b])
                p2.write_array(data[a:b])
            else:
                for r in data[a:b].tolist():
                    w2.write(tuple(r))
                    p2.write(tuple(r))
        w1.close()
        w2.close()
        assert mixed.read_bytes() == one.read_bytes()
        assert np.array_equal(p2.array(4), p1.array(4))
    with pytest.raises(ValueError, match="shape"):
        RowBlocks(4, lambda b, n: None).write_array(np.zeros((3, 5)))
