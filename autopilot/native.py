"""The control kernel and the CSV formatter compiled ahead of time into a CPython extension
module that needs only numpy at run time: a cache, keyed on what it is compiled from.

Why: a process that flies with numba's JIT pays for importing numba and initialising its CPU
target before the first tick — loading numba's on-disk cache forces that initialisation,
which imports scipy.linalg itself — 1.3–2.5 s on the 2-core development host, more than the
rest of a warm start (numpy + jsbsim ≈ 0.4 s; ``benchmarks/bench_startup.py``).  The module
built here holds the very functions the JIT compiles — every function of
:mod:`autopilot.control.kernel` that Python code calls, and
:func:`autopilot.csvformat.format_block` — compiled by ``numba.pycc`` from the same source
with the same IEEE (no fast-math) arithmetic, so flights are bit-for-bit those of the JIT
(``tests/test_native.py`` compares mission CSVs byte for byte).  Its functions are called
without numba's dispatcher, which also makes each call cheaper
(``benchmarks/bench_parts.py``).

How a machine ends up with it, without an extra step:

* :mod:`autopilot.control.kernel` and :mod:`autopilot.csvformat` call :func:`load` on
  import: the module of this key if the cache holds it, else ``None`` and they use numba's
  JIT exactly as before.
* A process that flew on the JIT starts, at its exit (``atexit``), one detached, niced
  build in the background (:func:`build_in_background`): after the run, so that it does not
  compete with the flight for the cores; once, because the process that starts it first
  creates the attempt's record (``O_EXCL``: of a pool of workers ending together, one
  wins), which stops every later process from trying again — a failed build, or one that
  died, is retried only by ``flywing kernel build``.  It says so in one line on stderr; if
  that build fails, the next run says why in one line, once.  The next process after a
  successful build starts on the native module.
* ``flywing kernel build`` builds it now; ``flywing kernel status`` says what this process
  would load and why; ``flywing kernel clean`` removes the modules of other keys (not done
  by itself: several checkouts or virtualenvs of different sources may share the cache,
  each with its own key — ~0.8 MB a module).

The key: SHA-256 of the sources it is compiled from (kernel.py, _lie_generated.py,
csvformat.py and this file, which holds the exported signatures), the numba, numpy and
Python versions and the platform.  A change to any of them is a new key, so a stale module
is never loaded — the JIT flies until the new one is built.  The file is
``$FLYWING_CACHE_DIR`` (else ``$XDG_CACHE_HOME/flywing``, else ``~/.cache/flywing``)
``/flywing_native-<key>.so``; it is built in a temporary file in that directory, checked
against the JIT on a set of calls, and renamed into place (atomic: a process sees the whole
module or none; several racing builders are serialised by an ``flock`` on
``<key>.lock``, and a loser finds the module built and stops).  The code is built for
the generic CPU of the architecture, not the build host's, so a cache in a home directory
shared between machines stays valid.

Switches (environment): ``FLYWING_NATIVE=0`` — never load or build (numba's JIT, as before
this module); ``FLYWING_NATIVE=nobuild`` — load the module if it is there, never start a
build (the test suite sets this: its processes must not start compilers); unset or ``1`` —
the default above.  ``NUMBA_DISABLE_JIT=1`` (the interpreted path) also disables this
module: the kernel then runs as plain Python, unchanged.

Caveat, why the kernel's callers build their own arrays: an exported function does not
check its arguments' types as numba's dispatcher does (it would compile a new version for a
new type); arrays must be float64 (uint8 / int64 where declared) ndarrays of the declared
dimensions — what every class in :mod:`autopilot.control` and
:class:`~autopilot.csvformat.BlockFormatter` pass.

Run as ``python -m autopilot.native build|status|clean``; ``_build KEY`` is the builder's
entry.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import errno
import fcntl
import hashlib
import importlib.machinery
import importlib.util
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

#: The extension module's name (its ``PyInit_``); the file name carries the key.
MODULE_NAME = "flywing_native"
ENV_SWITCH = "FLYWING_NATIVE"
ENV_CACHE_DIR = "FLYWING_CACHE_DIR"

_PKG = Path(__file__).resolve().parent
#: What the module is compiled from (relative to the package), in the key in this order.
SOURCES = ("control/kernel.py", "control/_lie_generated.py", "csvformat.py", "native.py",
           "burst.py", "plant/_cxx_calls.py", "plant/properties.py", "plant/jsbsim_plant.py",
           "control/reference.py", "sim.py", "control/tecs.py", "frames.py")

_A = "f8[:]"  # any layout: a caller's slice is as good as a whole array
_F8 = ("f8",)
#: Exported functions: (module, name, argument types).  The return type is what numba infers
#: for these arguments (the JIT's own), read at build time.
EXPORTS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("kernel", "scheme_tick", _F8 * 17 + (_A,) * 3 + _F8 * 3),
    ("kernel", "measurement_ok", _F8 * 8),
    ("kernel", "lie_terms", _F8 * 7 + ("UniTuple(f8, 17)",)),
    ("kernel", "lie_constants", (_A,)),
    ("kernel", "hsmo_step", (_A, _A, _A, "f8", "f8", _A, _A, _A, "i8", "i8")),
    ("kernel", "eso_step", (_A, _A, "f8", "f8", "f8", _A, _A, _A, _A, "i8")),
    ("kernel", "observer_step", (_A, _A, _A, "f8", "f8", "f8", "f8", _A)),
    ("kernel", "guard_gain", _F8 * 4 + (_A,)),
    ("kernel", "ccntsm_compute", _F8 * 16 + ("b1",) + _F8 * 6 + (_A,)),
    ("kernel", "cndi_compute", _F8 * 15 + (_A,)),
    ("kernel", "shaper_axis_step", ("f8", _A, "f8", "f8", "f8[:, :]", _A, "f8", _A)),
    ("kernel", "wrap_pi", ("f8",)),
    ("kernel", "lateral_law", _F8 * 5 + ("b1",) + _F8 * 3 + (_A,)),
    ("kernel", "bank_law", _F8 * 7 + (_A,)),
    ("csvformat", "format_block", ("f8[:, :]", "i8", "u1[:]", "i8[:]", _A, "u1[:, :]")),
    ("burst", "fly_burst", ("i8", "i8[:]", "i8", "i8[:]", "i8[:]", "i8[:]", "i8", "f8")
     + (_A,) * 14 + ("f8[:, :]", "i8", "f8[:, :]", _A, "i8[:]", _A, "i8")),
    ("burst", "hypot2", ("f8", "f8")),
    ("burst", "metrics_block", ("f8[:, :]", "i8", "i8", _A, _A, "f8", "f8")),
)
#: Exports that release the GIL around the call, as numba's ``nogil=True`` does under the JIT:
#: the CSV writer's background thread formats while a burst flies (a burst calls no Python:
#: JSBSim through its C++, arrays only).
NOGIL = frozenset({"format_block", "fly_burst"})


def switch() -> str:
    """'off', 'nobuild' or 'auto', from ``FLYWING_NATIVE`` and ``NUMBA_DISABLE_JIT``."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0").strip() not in ("", "0"):
        return "off"  # the interpreted path stays exactly as it was
    v = os.environ.get(ENV_SWITCH, "").strip().lower()
    if v in ("0", "off", "no", "false"):
        return "off"
    if v == "nobuild":
        return "nobuild"
    return "auto"


def cache_dir() -> Path:
    """Where the native modules live (not created here)."""
    d = os.environ.get(ENV_CACHE_DIR)
    if d:
        return Path(d)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flywing"


def key_of(sources: dict[str, bytes], versions: tuple[str, ...]) -> str:
    """SHA-256 (hex) of the sources (name → contents) and the version strings."""
    h = hashlib.sha256()
    for name, text in sources.items():
        h.update(name.encode() + b"\0" + hashlib.sha256(text).digest())
    for part in versions:
        h.update(b"\0" + part.encode())
    return h.hexdigest()


def package_version(name: str, version_file: str = "_version.py") -> str:
    """A digest of the package's version file (numba's and llvmlite's ``_version.py`` hold the
    release and its git revision), found without importing the package — importing numba is
    what this module avoids, and ``importlib.metadata`` costs ~0.05–0.2 s of imports."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin:
        return f"{name} absent"
    try:
        text = (Path(spec.origin).parent / version_file).read_bytes()
    except OSError:
        return f"{name} at {spec.origin}"  # no version file: its location at least
    return f"{name} {hashlib.sha256(text).hexdigest()}"


def build_key_versions() -> tuple[str, ...]:
    """The numba, llvmlite, numpy and Python versions and the platform, as strings."""
    import numpy

    return (package_version("numba"), package_version("llvmlite"), numpy.__version__,
            sys.version, sys.implementation.cache_tag, sys.platform, platform.machine(),
            importlib.machinery.EXTENSION_SUFFIXES[0])


@cache
def build_key() -> str:
    """The key of this installation: :func:`key_of` the :data:`SOURCES` and
    :func:`build_key_versions`."""
    return key_of({rel: (_PKG / rel).read_bytes() for rel in SOURCES}, build_key_versions())


def module_path(key: str | None = None) -> Path:
    """The module file of ``key`` (default: this process's key)."""
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return cache_dir() / f"{MODULE_NAME}-{(key or build_key())[:32]}{suffix}"


def _record_path(key: str) -> Path:
    """A build's record: why it failed, or that it started and has not finished."""
    return cache_dir() / f"{MODULE_NAME}-{key[:32]}.failed"


def _reported_path(key: str) -> Path:
    """Exists once a failed build of ``key`` has been reported to someone."""
    return cache_dir() / f"{MODULE_NAME}-{key[:32]}.reported"


def _lock_path(key: str) -> Path:
    return cache_dir() / f"{MODULE_NAME}-{key[:32]}.lock"


def _log_path(key: str) -> Path:
    return cache_dir() / f"{MODULE_NAME}-{key[:32]}.log"


def _import_file(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    if spec is None or spec.loader is None:  # pragma: no cover - an extension path always has
        raise ImportError(f"cannot load {path}")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def compiler(**jit_options: Any) -> tuple[Any, str]:
    """How this process compiles the functions of the kernel's modules: ``(compile, mode)``.

    ``compile(fn)`` gives the function to call in ``fn``'s place: the native module's of
    that name when this key's module is loaded (``mode`` 'native'; a function that module
    does not export is called only from compiled code, and stays as it is), else numba's
    ``njit(cache=True, **jit_options)`` ('jit'; 'interpreted' under ``NUMBA_DISABLE_JIT=1``),
    else ``fn`` itself when numba is missing ('interpreted').  Numba is imported only when
    the native module is not loaded.
    """
    mod = load()
    if mod is not None:
        return (lambda fn: getattr(mod, fn.__name__, fn)), "native"
    try:  # numba is a dependency; the fallback keeps the package importable without it
        from numba import config, njit
    except ImportError:  # pragma: no cover - exercised only without numba installed
        return (lambda fn: fn), "interpreted"
    mode = "interpreted" if config.DISABLE_JIT else "jit"  # type: ignore[attr-defined]
    return (lambda fn: njit(cache=True, **jit_options)(fn)), mode


#: Why :func:`load` returned None (for ``flywing kernel status``), or '' when it loaded.
load_problem = ""


@cache
def load() -> ModuleType | None:
    """This key's native module, or None (switched off, not built yet, or unloadable: the
    callers then compile with numba's JIT).  Registers the background build when it is not
    built and the switch allows it."""
    global load_problem
    mode = switch()
    if mode == "off":
        load_problem = "switched off (FLYWING_NATIVE=0 or NUMBA_DISABLE_JIT=1)"
        return None
    try:
        key = build_key()
        path = module_path(key)
        if path.is_file():
            mod = _import_file(path)
            missing = [name for _, name, _ in EXPORTS if not hasattr(mod, name)]
            if not missing:
                load_problem = ""
                return mod
            load_problem = f"{path} lacks {', '.join(missing)}: `flywing kernel build`"
        else:
            load_problem = f"not built yet for this source ({path.name})"
    except (OSError, ImportError) as e:
        load_problem = f"cannot load the native module: {e}; `flywing kernel build`"
    if mode == "auto":
        atexit.register(build_in_background)
    return None


def status() -> dict[str, Any]:
    """What this process loads and why, and what the cache holds for this key."""
    key = build_key()
    rec = _record_path(key)
    mod = load()
    return {
        "switch": switch(), "key": key, "cache_dir": str(cache_dir()),
        "module": str(module_path(key)), "built": module_path(key).is_file(),
        "loaded": mod is not None, "why_not_loaded": load_problem,
        "last_build_problem": ("" if not rec.is_file() else "being built now"
                               if _building(key) else rec.read_text().strip()),
    }


def _building(key: str) -> bool:
    """Whether a process holds the build lock of ``key`` now."""
    try:
        with _locked(key, blocking=False) as got:
            return not got
    except OSError:
        return False


@contextlib.contextmanager
def _locked(key: str, blocking: bool) -> Iterator[bool]:
    """Hold the build lock of ``key`` (yields False when ``blocking`` is False and another
    process holds it).  flock is released by the kernel if the holder dies."""
    cache_dir().mkdir(parents=True, exist_ok=True)
    with open(_lock_path(key), "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except OSError as e:
            if e.errno in (errno.EWOULDBLOCK, errno.EACCES, errno.EAGAIN):
                yield False
                return
            raise
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def build(force: bool = False, claimed: bool = False) -> tuple[bool, str]:
    """Build this key's module now unless it is there (``force``: also after a failed
    attempt, the explicit command; ``claimed``: the attempt's record is the caller's, the
    background build).  Waits for a build another process is running.
    Returns (built or present, one line saying what happened)."""
    key = build_key()
    path = module_path(key)
    try:
        with _locked(key, blocking=True):
            if path.is_file():
                problem = _unloadable(path)
                if not problem:
                    return True, f"native kernel present: {path}"
                if not force:
                    return False, f"native kernel unusable: {problem}"
            rec = _record_path(key)
            if rec.is_file() and not (force or claimed):
                return False, f"native kernel not built: {rec.read_text().strip()}"
            _reported_path(key).unlink(missing_ok=True)
            return _build_locked(key, path)
    except OSError as e:
        return False, f"native kernel not built: cannot use the cache directory: {e}"


def _unloadable(path: Path) -> str:
    """Why the module at ``path`` cannot serve ('' when it can: it imports and has every
    export)."""
    try:
        mod = _import_file(path)
    except (OSError, ImportError) as e:
        return f"cannot load {path}: {e}"
    missing = [name for _, name, _ in EXPORTS if not hasattr(mod, name)]
    return f"{path} lacks {', '.join(missing)}" if missing else ""


def _build_locked(key: str, path: Path) -> tuple[bool, str]:
    """Run the builder in a child process (numba's JIT in it, nothing of this process's state),
    with the lock held.  Records the outcome."""
    rec = _record_path(key)
    rec.write_text(f"a build started at {time.strftime('%Y-%m-%d %H:%M:%S')} (pid "
                   f"{os.getpid()}) did not finish; `flywing kernel build` tries again\n")
    env = dict(os.environ, **{ENV_SWITCH: "0"})
    t0 = time.perf_counter()
    with open(_log_path(key), "w") as log:
        r = subprocess.run([sys.executable, "-m", "autopilot.native", "_build", key],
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


def build_in_background() -> None:
    """At the exit of a run on the JIT: start one detached, niced build of this key's module
    unless it is built or was attempted already (no retry every run), or say once, in one
    line, why an earlier background build failed.  Never raises."""
    try:
        key = build_key()
        if module_path(key).is_file():
            return
        cache_dir().mkdir(parents=True, exist_ok=True)
        rec = _record_path(key)
        try:  # claim the attempt: of the processes ending together (a pool), one starts it
            fd = os.open(rec, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            _report_failure_once(key)
            return
        with os.fdopen(fd, "w") as fh:
            fh.write(f"a background build started at {time.strftime('%Y-%m-%d %H:%M:%S')} "
                     "did not finish; `flywing kernel build` tries again\n")
        subprocess.Popen([sys.executable, "-m", "autopilot.native", "build", "--background"],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True, close_fds=True)
        print("flywing: compiling the control kernel ahead of time in the background, once "
              "(about a minute); later runs start faster — `flywing kernel status`",
              file=sys.stderr)
    except Exception:  # an optimisation: never fail the run that flew
        return


#: A started build whose record is older than this, with nobody holding the lock, died.
DEAD_BUILD_S = 3600.0


def _report_failure_once(key: str) -> None:
    """One line on stderr, the first time a run finds a failed (or dead) build of ``key``
    that nobody was shown; nothing while a build may still be running (its record says it
    started, and the lock is held or the record is recent: the builder of a just-claimed
    attempt may not hold the lock yet)."""
    rec = _record_path(key)
    started = not rec.read_text().startswith("build failed")
    if started and (time.time() - rec.stat().st_mtime < DEAD_BUILD_S or _building(key)):
        return
    try:
        os.close(os.open(_reported_path(key), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return
    why = _record_path(key).read_text().strip()
    print(f"flywing: the native kernel is not built, flights use numba's JIT: {why}",
          file=sys.stderr)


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

    from autopilot import burst, csvformat
    from autopilot.control import kernel

    modules = {"kernel": kernel, "csvformat": csvformat, "burst": burst}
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
        _check_against_jit(_import_file(built), kernel, csvformat)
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

    from autopilot.control.lateral import LateralGains
    from autopilot.control.params import params_for
    from autopilot.control.scheme import SCHEMES, config_named, scheme_params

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
        n = fn(block, 64, out, ends, csvformat._POW10, csvformat._QUADS)
        outs.append((out[:n].tobytes(), ends.tobytes()))
    if outs[0] != outs[1]:
        raise RuntimeError("the native format_block differs from the JIT's")


def main(argv: list[str] | None = None) -> int:
    """``python -m autopilot.native build|status|clean`` (``flywing kernel`` is the same)."""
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
            _reported_path(build_key()).touch()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
