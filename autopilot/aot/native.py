"""The ahead-of-time builder of the native module: the tick parts of :mod:`autopilot.tick`
(:data:`autopilot.tick.native.EXPORTS`) compiled by ``numba.pycc`` into a CPython extension
module that needs only numpy at run time, in the per-user cache under this source's key.

The top layer: it imports the tick modules it compiles and the laws it checks the module
against; nothing imports it (a run that flew on the JIT starts it as a process:
:func:`autopilot.tick.native.build_in_background`).  Why and how: ``docs/design/compiled.md``.

``flywing kernel build|status|clean`` (or ``python -m autopilot.aot.native``); ``_build KEY``
is the builder's entry.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

from autopilot.core.compile import ENV_SWITCH, MODULE_NAME, cache_dir, switch
from autopilot.tick import native as _runtime
from autopilot.tick.native import (
    EXPORTS,
    NOGIL,
    build_in_background,
    build_key,
    building,
    import_file,
    load,
    locked,
    missing_exports,
    module_path,
    record_path,
    reported_path,
)


def _log_path(key: str) -> Path:
    return cache_dir() / f"{MODULE_NAME}-{key[:32]}.log"


def status() -> dict[str, Any]:
    """What this process loads and why, and what the cache holds for this key."""
    key = build_key()
    rec = record_path(key)
    mod = load()
    return {
        "switch": switch(), "key": key, "cache_dir": str(cache_dir()),
        "module": str(module_path(key)), "built": module_path(key).is_file(),
        "loaded": mod is not None, "why_not_loaded": _runtime.load_problem,
        "last_build_problem": ("" if not rec.is_file() else "being built now"
                               if building(key) else rec.read_text().strip()),
    }


def build(force: bool = False, claimed: bool = False) -> tuple[bool, str]:
    """Build this key's module now unless it is there (``force``: also after a failed
    attempt, the explicit command; ``claimed``: the attempt's record is the caller's, the
    background build).  Waits for a build another process is running.
    Returns (built or present, one line saying what happened)."""
    key = build_key()
    path = module_path(key)
    try:
        with locked(key, blocking=True):
            if path.is_file():
                problem = _unloadable(path)
                if not problem:
                    return True, f"native kernel present: {path}"
                if not force:
                    return False, f"native kernel unusable: {problem}"
            rec = record_path(key)
            if rec.is_file() and not (force or claimed):
                return False, f"native kernel not built: {rec.read_text().strip()}"
            reported_path(key).unlink(missing_ok=True)
            return _build_locked(key, path)
    except OSError as e:
        return False, f"native kernel not built: cannot use the cache directory: {e}"


def _unloadable(path: Path) -> str:
    """Why the module at ``path`` cannot serve ('' when it can: it imports and has every
    export)."""
    try:
        mod = import_file(path)
    except (OSError, ImportError) as e:
        return f"cannot load {path}: {e}"
    missing = missing_exports(mod)
    return f"{path} lacks {', '.join(missing)}" if missing else ""


def _build_locked(key: str, path: Path) -> tuple[bool, str]:
    """Run the builder in a child process (numba's JIT in it, nothing of this process's state),
    with the lock held.  Records the outcome."""
    rec = record_path(key)
    rec.write_text(f"a build started at {time.strftime('%Y-%m-%d %H:%M:%S')} (pid "
                   f"{os.getpid()}) did not finish; `flywing kernel build` tries again\n")
    env = dict(os.environ, **{ENV_SWITCH: "0"})
    t0 = time.perf_counter()
    with open(_log_path(key), "w") as log:
        r = subprocess.run([sys.executable, "-m", "autopilot.aot.native", "_build", key],
                           stdout=log, stderr=subprocess.STDOUT, env=env, check=False)
    took = time.perf_counter() - t0
    if r.returncode == 0 and path.is_file():
        rec.unlink(missing_ok=True)
        return True, f"native kernel built in {took:.0f} s: {path}"
    reason = _last_line(_log_path(key)) or f"the builder exited with status {r.returncode}"
    rec.write_text(f"build failed ({reason}); log {_log_path(key)}; `flywing kernel build` "
                   "tries again\n")
    return False, f"native kernel not built, flying on numba's JIT: {reason}"


def _last_line(path: Path) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines()
                 if ln.strip()]
    except OSError:
        return ""
    return lines[-1][:300] if lines else ""


def prune() -> list[Path]:
    """Remove the modules and records of other keys from the cache; returns what went."""
    keep = build_key()[:32]
    gone = []
    d = cache_dir()
    if d.is_dir():
        for p in d.glob(f"{MODULE_NAME}-*"):
            if keep not in p.name and not p.name.endswith(".tmp"):
                with contextlib.suppress(OSError):
                    p.unlink()
                    gone.append(p)
    return gone


# ---------------------------------------------------------------------------------------------
# The builder (a child process with numba's JIT: FLYWING_NATIVE=0)


def _builder(key: str) -> None:
    """Compile the exports with numba.pycc into a temporary file next to the module, check it
    against the JIT, rename it into place.  Raises on any problem (the parent records it)."""
    if switch() != "off":
        raise RuntimeError("the builder must run with FLYWING_NATIVE=0")
    if build_key() != key:
        raise RuntimeError("the sources changed while the build started; run it again")
    try:
        from numba.pycc import CC
        from numba.pycc import compiler as pycc_compiler
    except ImportError as e:
        raise RuntimeError(f"numba.pycc is not available ({e})") from e
    from numba.core import sigutils

    # the tick modules named by the exports, imported by name (no list kept by hand)
    modules = {m: importlib.import_module(f"autopilot.tick.{m}") for m, _, _ in EXPORTS}
    path = module_path(key)
    tmp_dir = Path(tempfile.mkdtemp(prefix=f"{MODULE_NAME}-build-", dir=cache_dir()))
    try:
        cc = CC(MODULE_NAME, source_module=__name__)
        cc.output_dir = str(tmp_dir)
        cc.output_file = path.name
        cc.target_cpu = "generic"  # not the build host's: caches may be shared
        for mod_name, name, args in EXPORTS:
            disp = getattr(modules[mod_name], name)
            argtys = sigutils.normalize_signature("(" + ", ".join(args) + ",)")[0]
            disp.compile(argtys)  # the JIT's own typing gives the return type
            cc.export(name, disp.overloads[tuple(argtys)].signature)(disp.py_func)
        _release_gil_for(pycc_compiler, NOGIL)
        cc.compile()
        built = tmp_dir / path.name
        _check_against_jit(import_file(built), modules["kernel"], modules["csvformat"])
        os.replace(built, path)
    finally:
        for p in tmp_dir.glob("*"):
            with contextlib.suppress(OSError):
                p.unlink()
        with contextlib.suppress(OSError):
            tmp_dir.rmdir()


def _release_gil_for(pycc_compiler: Any, names: frozenset[str]) -> None:
    """Compile ``names`` with ``release_gil`` (pycc has no per-export nogil option; its
    wrapper honours the flag numba's own ``nogil=True`` sets)."""
    orig = pycc_compiler.compile_extra

    def compile_extra(typingctx: Any, targetctx: Any, func: Any, args: Any, return_type: Any,
                      flags: Any, locals: Any, library: Any = None) -> Any:
        if func.__name__ in names:
            flags = flags.copy()
            flags.release_gil = True
        return orig(typingctx, targetctx, func, args, return_type, flags, locals,
                    library=library)

    pycc_compiler.compile_extra = compile_extra


def _check_against_jit(native: ModuleType, kernel: Any, csvformat: Any) -> None:
    """The native module must give what the JIT gives, bit for bit, on a short flight of every
    scheme on synthetic measurements, and format the same CSV (a check of the build, not of
    the arithmetic: tests/test_native.py flies missions both ways)."""
    import numpy as np

    from autopilot.controllers.lateral import LateralGains
    from autopilot.controllers.paper.scheme import SCHEMES, config_named, scheme_params
    from autopilot.model.params import params_for

    p = params_for("printed")
    rng = np.random.default_rng(1)
    for name in SCHEMES:
        prm = scheme_params(name, p, config_named("default"), 0.001)
        st_j, st_n = np.zeros(kernel.STATE_SIZE), np.zeros(kernel.STATE_SIZE)
        out_j, out_n = np.zeros(kernel.OUT_SIZE), np.zeros(kernel.OUT_SIZE)
        for i in range(200):
            meas = (100.0 + rng.normal(), 25.0 + rng.normal(), 0.01 * rng.normal(),
                    0.08 + 0.01 * rng.normal(), 0.01 * rng.normal(), 0.54, 0.0, 1.2)
            ref = (100.0, 0.0, 0.0, 0.0, 0.0, 25.0, 0.0, 0.0, 0.0)
            meas_d = (0.1 * rng.normal(), 0.1 * rng.normal(), 0.1 * rng.normal())
            a = kernel.scheme_tick(*meas, *ref, st_j, prm, out_j, *meas_d)
            b = native.scheme_tick(*meas, *ref, st_n, prm, out_n, *meas_d)
            if a != b or st_j.tobytes() != st_n.tobytes() or out_j.tobytes() != out_n.tobytes():
                raise RuntimeError(f"the native scheme_tick differs from the JIT's ({name}, "
                                   f"tick {i})")
    lg = LateralGains().vector()
    for x in rng.normal(size=(50, 9)):
        args = (*x[:5], True, *x[5:8], lg)
        if kernel.lateral_law(*args) != native.lateral_law(*args):
            raise RuntimeError("the native lateral_law differs from the JIT's")
    block = rng.standard_normal((64, 12)) * 10.0 ** rng.integers(-12, 12, (64, 12))
    outs = []
    for fn in (csvformat.format_block, native.format_block):
        out = np.empty(64 * (csvformat.MAX_VALUE_CHARS * 12 + 1), dtype=np.uint8)
        ends = np.empty(64, dtype=np.int64)
        n = fn(block, 64, out, ends, csvformat.POW10, csvformat.QUADS)
        outs.append((out[:n].tobytes(), ends.tobytes()))
    if outs[0] != outs[1]:
        raise RuntimeError("the native format_block differs from the JIT's")


def main(argv: list[str] | None = None) -> int:
    """``python -m autopilot.aot.native build|status|clean`` (``flywing kernel`` is the same)."""
    ap = argparse.ArgumentParser(prog="flywing kernel", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="compile the native kernel now (into the cache)")
    b.add_argument("--background", action="store_true", help=argparse.SUPPRESS)
    sub.add_parser("status", help="what this process would load, and why")
    sub.add_parser("clean", help="remove the modules of other keys (other sources/versions)")
    bb = sub.add_parser("_build", help=argparse.SUPPRESS)
    bb.add_argument("key")
    args = ap.parse_args(argv)
    return run(args.cmd, getattr(args, "background", False), getattr(args, "key", ""))


def run(cmd: str, background: bool = False, key: str = "") -> int:
    """One ``kernel`` command; the exit status."""
    if cmd == "_build":
        _builder(key)
        return 0
    if cmd == "clean":
        for p in prune():
            print(f"removed {p}")
        return 0
    if cmd == "status":
        print(json.dumps(status(), indent=2))
        atexit.unregister(build_in_background)  # asking is not flying: start nothing
        return 0
    if background:  # the detached build: a low priority, once, quietly
        with contextlib.suppress(OSError):
            os.nice(10)
        ok, _ = build(claimed=True)
        return 0 if ok else 1
    if switch() == "off":
        print("native kernel: switched off (FLYWING_NATIVE=0 or NUMBA_DISABLE_JIT=1); "
              "nothing built", file=sys.stderr)
        return 1
    ok, msg = build(force=True)
    print(msg, file=sys.stderr if not ok else sys.stdout)
    if not ok:  # shown here: later runs need not say it again
        with contextlib.suppress(OSError):
            reported_path(build_key()).touch()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
