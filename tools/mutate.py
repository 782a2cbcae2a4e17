"""A small mutation tester: does the suite notice when the code is wrong?

For each target file it makes mutants — one small change each, of the kinds a slip of the
hand makes: a comparison loosened or flipped (``<`` → ``<=``, ``==`` → ``!=``), an arithmetic
operator swapped (``+`` ↔ ``-``, ``*`` ↔ ``/``), a sign dropped (``-x`` → ``x``), a number
changed (an integer + 1, a float × 1.5, a zero → 1), ``and`` ↔ ``or``, a condition negated —
picks a fixed, evenly spread sample of them (seeded), and runs the target's tests against
each on a copy of the repository (``git archive HEAD``: the working tree is never touched;
only committed code and tests count).
A mutant is *killed* when a test fails (or the run times out), *survives* when every test
passes.  Survivors are printed for a person to judge: some are equivalent (no behaviour
changes) or harmless, some are missing tests.

    python tools/mutate.py                      # every target, the default sample
    python tools/mutate.py --per-file 4 --only tick/kernel.py
    python tools/mutate.py --second-pass        # the survivors against the mission tests
                                                # (at the commit the records name)
    python tools/mutate.py --per-file 6 --exclude mavlink_bridge/mission.py
    python tools/mutate.py --recheck --results runs/mutation-X.jsonl
                                                # its survivors against HEAD's tests

Why not mutmut: mutmut 3 rewrites every function of a module into trampolines to switch
mutants at run time, which numba cannot compile (the tick parts are numba functions) and
which subprocess-spawning tests bypass; a copy per run and a plain file rewrite work with
both, at the cost of a pytest start per mutant.
"""

from __future__ import annotations

import argparse
import ast
import functools
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent

#: Target file (relative to the repository) → the tests that should notice a mutant of it.
TARGETS: dict[str, tuple[str, ...]] = {
    "autopilot/tick/kernel.py": ("tests/test_laws.py", "tests/test_hsmo.py", "tests/test_eso.py",
                                 "tests/test_lateral.py", "tests/test_kernel.py",
                                 "tests/test_scheme.py", "tests/test_reference.py"),
    "autopilot/tick/tecs.py": ("tests/test_tecs.py", "tests/test_ap_tecs.py"),
    "autopilot/tick/plant_terms.py": ("tests/test_plant_terms.py", "tests/test_sim_loop.py"),
    "autopilot/tick/wind.py": ("tests/test_plant_terms.py", "tests/test_sim_loop.py"),
    "autopilot/tick/metrics.py": ("tests/test_plant_terms.py", "tests/test_metrics.py"),
    "autopilot/tick/row.py": ("tests/test_plant_terms.py", "tests/test_runner.py"),
    "autopilot/tick/reference.py": ("tests/test_reference.py", "tests/test_burst.py"),
    "autopilot/tick/nav.py": ("tests/test_l1.py", "tests/test_navigation.py",
                              "tests/test_burst.py"),
    "autopilot/tick/sensors.py": ("tests/test_sensors.py",),
    "autopilot/tick/estimator.py": ("tests/test_sensors.py",),
    "autopilot/world/estimation.py": ("tests/test_sensors.py",),
    "autopilot/guidance/navigator.py": ("tests/test_navigation.py",),
    "autopilot/guidance/l1.py": ("tests/test_l1.py", "tests/test_navigation.py"),
    "mavlink_bridge/mission.py": ("tests/test_bridge_mission.py",),
    "mavlink_bridge/setpoints.py": ("tests/test_bridge_units.py", "tests/test_bridge_udp.py",
                                    "tests/test_bridge_abuse.py"),
    "mavlink_bridge/telemetry.py": ("tests/test_bridge_units.py", "tests/test_bridge_udp.py"),
}
#: The default sample per target file.
PER_FILE = 8
#: What a survivor of its mapped tests is run against next (``--second-pass``): every
#: mission flown to its pass criteria, the paper's claims, the flights on sensors and the
#: MAVLink vehicle — the suite's behaviour tests, in parallel.
SECOND_PASS = ("tests/test_missions.py", "tests/test_paper_claims.py",
               "tests/test_serve_nav.py", "tests/test_serve.py", "tests/test_bridge_mission.py",
               "tests/test_sensors.py", "tests/test_navigation.py")


@dataclass(frozen=True)
class Mutant:
    """One change: in ``file`` at ``line``:``col``, ``what`` (e.g. '< → <=')."""

    file: str
    index: int  # among the file's candidates, in source order
    line: int
    col: int
    what: str


_CMP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
        ast.NotEq: ast.Eq}
_BIN = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult}
_SYM = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!=",
        ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}


def _in_functions(tree: ast.Module) -> Iterator[ast.AST]:
    """Nodes inside function bodies (module-level tables and docstrings are not mutated:
    their tests are of another kind), docstrings and type annotations excluded."""
    skip: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            body = fn.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                skip.add(id(body[0].value))
            for a in [*fn.args.args, *fn.args.kwonlyargs, *fn.args.posonlyargs]:
                if a.annotation is not None:
                    skip |= {id(n) for n in ast.walk(a.annotation)}
            if fn.returns is not None:
                skip |= {id(n) for n in ast.walk(fn.returns)}
            for stmt in body:
                for n in ast.walk(stmt):
                    if isinstance(n, ast.AnnAssign):
                        skip |= {id(m) for m in ast.walk(n.annotation)}
                    if id(n) not in skip:
                        yield n


def candidates(tree: ast.Module) -> list[tuple[ast.AST, str, str]]:
    """(node, kind, description) of every mutable spot, in source order."""
    seen: set[int] = set()
    out: list[tuple[ast.AST, str, str]] = []
    for n in _in_functions(tree):
        if id(n) in seen:
            continue
        seen.add(id(n))
        if isinstance(n, ast.Compare) and type(n.ops[0]) in _CMP:
            cmp = type(n.ops[0])
            out.append((n, "cmp", f"{_SYM[cmp]} → {_SYM[_CMP[cmp]]}"))
        elif isinstance(n, ast.BinOp) and type(n.op) in _BIN:
            bop = type(n.op)
            out.append((n, "bin", f"{_SYM[bop]} → {_SYM[_BIN[bop]]}"))
        elif isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.USub):
            out.append((n, "neg", "-x → x"))
        elif isinstance(n, ast.BoolOp):
            out.append((n, "bool", "and → or" if isinstance(n.op, ast.And) else "or → and"))
        elif isinstance(n, ast.If):
            out.append((n, "if", "if c → if not c"))
        elif (isinstance(n, ast.Constant) and type(n.value) in (int, float)
              and not isinstance(n.value, bool)):
            v = n.value
            assert isinstance(v, int | float)
            new = v + 1 if isinstance(v, int) else (1.0 if v == 0.0 else v * 1.5)
            out.append((n, "num", f"{v!r} → {new!r}"))
    out.sort(key=lambda c: (getattr(c[0], "lineno", 0), getattr(c[0], "col_offset", 0)))
    return out


def mutate_source(src: str, index: int) -> tuple[str, Mutant]:
    """The source with candidate ``index`` mutated (``ast.unparse``: formatting is lost,
    behaviour is not)."""
    tree = ast.parse(src)
    node, kind, what = candidates(tree)[index]
    if kind == "cmp":
        node.ops[0] = _CMP[type(node.ops[0])]()  # type: ignore[attr-defined]
    elif kind == "bin":
        node.op = _BIN[type(node.op)]()  # type: ignore[attr-defined]
    elif kind == "neg":
        node.op = ast.UAdd()  # type: ignore[attr-defined]
    elif kind == "bool":
        node.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()  # type: ignore
    elif kind == "if":
        node.test = ast.UnaryOp(ast.Not(), node.test)  # type: ignore[attr-defined]
    else:
        v = node.value  # type: ignore[attr-defined]
        node.value = v + 1 if isinstance(v, int) else (1.0 if v == 0.0 else v * 1.5)  # type: ignore
    ast.fix_missing_locations(tree)
    m = Mutant("", index, getattr(node, "lineno", 0), getattr(node, "col_offset", 0), what)
    return ast.unparse(tree), m


def sample(n_candidates: int, k: int, seed: int) -> list[int]:
    """k indices spread over the file: one drawn at random from each of k equal strata."""
    if k >= n_candidates:
        return list(range(n_candidates))
    rng = random.Random(seed)
    edges = [round(i * n_candidates / k) for i in range(k + 1)]
    return [rng.randrange(edges[i], edges[i + 1]) for i in range(k)]


def run_tests(copy: Path, tests: tuple[str, ...], timeout_s: float, workers: int = 0
              ) -> tuple[str, float, str]:
    """('killed' | 'survived' | 'timeout', seconds, the last line of pytest's output);
    ``workers`` > 0: that many xdist workers, every test (slow ones too)."""
    env = dict(os.environ, PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1")
    t0 = time.perf_counter()
    opts = ["-x", "-n", str(workers)] if workers else ["-x", "-m", "not slow"]
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            *opts, *tests], cwd=copy, env=env, capture_output=True,
                           text=True, timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0, ""
    last = (r.stdout.strip().splitlines() or [""])[-1]
    return ("survived" if r.returncode == 0 else "killed"), time.perf_counter() - t0, last


def _with_mutant(copy: Path, r: dict[str, Any], run: Callable[[], tuple[str, float, str]]
                 ) -> tuple[Mutant, tuple[str, float, str]]:
    """``run()`` with the recorded mutant ``r`` applied to ``copy`` (restored after)."""
    f = r["file"]
    src = (copy / f).read_text()
    text, m = mutate_source(src, r["index"])
    (copy / f).write_text(text)
    try:
        return m, run()
    finally:
        (copy / f).write_text(src)


def _second_pass(copy: Path, results: Path, timeout_s: float, files: set[str]) -> None:
    """Each survivor of ``results`` in ``files`` again, against :data:`SECOND_PASS`; its
    record gains ``second`` ('killed' | 'survived' | 'timeout') and ``second_pytest``."""
    rows = [json.loads(x) for x in results.read_text().splitlines()]
    for r in rows:
        if r["status"] != "survived" or "second" in r or r["file"] not in files:
            continue
        m, (status, secs, last) = _with_mutant(copy, r, lambda: run_tests(
            copy, SECOND_PASS, timeout_s, workers=2))
        r["second"], r["second_pytest"] = status, last
        print(f"  second pass: {status:8s} {r['file']}:{m.line} {m.what}  ({secs:.0f} s)",
              flush=True)
        results.write_text("".join(json.dumps(x) + "\n" for x in rows))


def _recheck(results: Path, timeout_s: float, files: set[str]) -> None:
    """Each survivor of ``results`` in ``files`` again, at its own commit's code but against
    the tests of the working tree's HEAD (tests written since the run, for its survivors);
    its record gains ``recheck`` ('killed' | 'survived' | 'timeout'), ``recheck_tests`` (the
    commit of those tests) and ``recheck_pytest``."""
    rows = [json.loads(x) for x in results.read_text().splitlines()]
    tests_at = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, check=True,
                              capture_output=True, text=True).stdout.strip()
    by_commit: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        if r["status"] == "survived" and r["file"] in files:
            by_commit.setdefault(r["commit"], []).append(r)
    for commit, todo in by_commit.items():
        work = Path(tempfile.mkdtemp(prefix="flywing-recheck-"))
        try:
            copy = work / "repo"
            copy.mkdir()
            subprocess.run(f"git archive {commit} | tar -x -C {copy}", shell=True, cwd=REPO,
                           check=True)
            shutil.rmtree(copy / "tests")
            subprocess.run(f"git archive {tests_at} tests | tar -x -C {copy}", shell=True,
                           cwd=REPO, check=True)
            green: dict[tuple[str, ...], bool] = {}
            for r in todo:
                tests = tuple(r["tests"])
                if tests not in green:  # the later tests must pass on the unmutated code
                    status, secs, last = run_tests(copy, tests, timeout_s)
                    green[tests] = status == "survived"
                    print(f"{' '.join(tests)} at {commit} with the tests of {tests_at}: "
                          f"{'green' if green[tests] else 'NOT green: ' + last} "
                          f"({secs:.0f} s)", flush=True)
                if not green[tests]:
                    continue
                m, (status, secs, last) = _with_mutant(
                    copy, r, functools.partial(run_tests, copy, tests, timeout_s))
                r["recheck"], r["recheck_tests"], r["recheck_pytest"] = status, tests_at, last
                print(f"  recheck: {status:8s} {r['file']}:{m.line} {m.what}  ({secs:.0f} s)",
                      flush=True)
                results.write_text("".join(json.dumps(x) + "\n" for x in rows))
        finally:
            shutil.rmtree(work, ignore_errors=True)


def _killed(r: dict[str, Any]) -> bool:
    """Killed by its tests, by the second pass or by the recheck's later tests."""
    return (r["status"] != "survived" or r.get("second") in ("killed", "timeout")
            or r.get("recheck") in ("killed", "timeout"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--per-file", type=int, default=PER_FILE)
    ap.add_argument("--seed", type=int, default=31)
    ap.add_argument("--only", action="append", default=[],
                    help="a target (relative to autopilot/ or the repository); repeatable")
    ap.add_argument("--exclude", action="append", default=[],
                    help="a target to leave out (matched like --only); repeatable")
    ap.add_argument("--results", type=Path, default=Path("runs/mutation.jsonl"),
                    help="one JSON line per mutant, appended as they finish")
    ap.add_argument("--timeout", type=float, default=900.0, help="per mutant run (s)")
    ap.add_argument("--second-pass", action="store_true",
                    help="run the recorded survivors (of the --only / --exclude targets) "
                         "again against SECOND_PASS (2 workers)")
    ap.add_argument("--recheck", action="store_true",
                    help="run the recorded survivors (of the --only / --exclude targets), at "
                         "their commit's code, against the tests of HEAD (tests written for "
                         "them since)")
    args = ap.parse_args(argv)
    targets = {f: t for f, t in TARGETS.items()
               if (not args.only or any(f.endswith(o) for o in args.only))
               and not any(f.endswith(x) for x in args.exclude)}
    old = [json.loads(x) for x in args.results.read_text().splitlines()] \
        if args.results.exists() else []
    if args.recheck:
        if not old:
            ap.error(f"{args.results}: no records to recheck")
        _recheck(args.results, args.timeout, set(targets))
        summarise(args.results)
        return 0
    recorded = {r.get("commit") for r in old}
    # a mutant is an index into its file's candidates: only meaningful at its own commit
    rev = "HEAD"
    if args.second_pass:
        if len(recorded) != 1 or None in recorded:
            ap.error(f"{args.results}: records of commits {sorted(map(str, recorded))}; the "
                     "second pass needs the records of one commit")
        rev = str(recorded.pop())
    head = subprocess.run(["git", "rev-parse", "--short", rev], cwd=REPO, check=True,
                          capture_output=True, text=True).stdout.strip()
    if not args.second_pass and recorded - {head}:
        ap.error(f"{args.results} holds mutants of {sorted(map(str, recorded))}, not of "
                 f"{head}: give a new --results file")
    work = Path(tempfile.mkdtemp(prefix="flywing-mutate-"))
    copy = work / "repo"
    copy.mkdir()
    subprocess.run(f"git archive {head} | tar -x -C {copy}", shell=True, cwd=REPO, check=True)
    print(f"mutants of commit {head}", flush=True)
    args.results.parent.mkdir(parents=True, exist_ok=True)
    done = {(r["file"], r["index"]) for r in old}
    try:
        if args.second_pass:
            _second_pass(copy, args.results, args.timeout, set(targets))
            return 0
        for f, tests in targets.items():
            status, secs, last = run_tests(copy, tests, args.timeout)
            if status != "survived":
                print(f"{f}: its tests fail unmutated ({last}); skipped", flush=True)
                continue
            print(f"{f}: tests green unmutated in {secs:.0f} s", flush=True)
            src = (copy / f).read_text()
            n = len(candidates(ast.parse(src)))
            for i in sample(n, args.per_file, args.seed + len(f)):
                if (f, i) in done:
                    continue
                text, m = mutate_source(src, i)
                (copy / f).write_text(text)
                try:
                    status, secs, last = run_tests(copy, tests, args.timeout)
                finally:
                    (copy / f).write_text(src)
                rec = asdict(m) | {"file": f, "status": status, "seconds": round(secs, 1),
                                   "tests": list(tests), "pytest": last, "commit": head}
                with args.results.open("a") as fh:
                    fh.write(json.dumps(rec) + "\n")
                print(f"  {status:8s} {f}:{m.line} {m.what}  ({secs:.0f} s)", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    summarise(args.results)
    return 0


def summarise(results: Path) -> None:
    """Kill counts, first pass and with the second, and the survivors."""
    rows = [json.loads(x) for x in results.read_text().splitlines()]
    first = sum(r["status"] != "survived" for r in rows)
    both = sum(_killed(r) for r in rows)
    n = max(len(rows), 1)
    commits = sorted({r.get("commit", "?") for r in rows})
    later = sorted({r["recheck_tests"] for r in rows if "recheck_tests" in r})
    print(f"commit{'s' if len(commits) > 1 else ''} {', '.join(commits)}"
          + (f"; rechecked against the tests of {', '.join(later)}" if later else ""))
    print(f"{first} of {len(rows)} mutants killed by their tests ({100 * first / n:.0f} %), "
          f"{both} with the second pass and the recheck ({100 * both / n:.1f} %)")
    for f in dict.fromkeys(r["file"] for r in rows):
        mine = [r for r in rows if r["file"] == f]
        k1 = sum(r["status"] != "survived" for r in mine)
        k2 = sum(_killed(r) for r in mine)
        print(f"  {f}: {k1} of {len(mine)} killed, {k2} with the second pass and the recheck")
    for r in rows:
        if not _killed(r):
            print(f"  survived: {r['file']}:{r['line']} {r['what']}")


if __name__ == "__main__":
    sys.exit(main())
