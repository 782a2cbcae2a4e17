"""Which compiled form this process flies the tick parts in: the ahead-of-time native module
of this source (:mod:`autopilot.aot.native` builds it), numba's JIT, or plain Python.

``compiler()`` gives every tick module its decorator; ``load()`` finds this key's native
module in the cache.  The key covers every source file of :mod:`autopilot.core`,
:mod:`autopilot.model` and :mod:`autopilot.tick` (found by package, not listed) and the
builder, with the numba, llvmlite, numpy and Python versions and the platform: a change to
any of them is a new key, so a stale module is never loaded.  Why there is a native module
at all, and how a machine gets one without an extra step, is in ``docs/design/compiled.md``.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import fcntl
import importlib.machinery
import importlib.util
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

from autopilot.core.compile import MODULE_NAME, cache_dir, key_of, package_version, switch

_PKG = Path(__file__).resolve().parent.parent
#: The packages the native module is compiled from, and the builder (it holds the export
#: signatures): every ``.py`` file in them is in the key.
SOURCE_PACKAGES = ("core", "model", "tick")
BUILDER = "aot/native.py"

_A = "f8[:]"  # any layout: a caller's slice is as good as a whole array
_F8 = ("f8",)
#: Exported functions: (module of autopilot.tick, name, argument types).  The return type is
#: what numba infers for these arguments (the JIT's own), read at build time.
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
    ("step", "fly_burst", ("i8", "i8[:]", "i8", "i8[:]", "i8[:]", "i8[:]", "i8", "f8")
     + (_A,) * 14 + ("f8[:, :]", "i8", "f8[:, :]", _A, "i8[:]", _A, "i8")
     + (_A,) * 3 + ("f8[:, :]", _A, "f8[:, :]", _A) + (_A,) * 2
     + (_A, "f8[:, :]", _A, _A, _A, _A, _A, _A)),
    ("tecs", "tecs_law_tick", (_A,) * 3 + _F8 * 11),
    ("plant_terms", "measure_raw", (_A, _A, _A)),
    ("plant_terms", "envelope_code", (_A, _A)),
    ("plant_terms", "truth_update", (_A, "f8", "f8", "f8", "f8")),
    ("plant_terms", "truth_values", (_A,) + _F8 * 7 + (_A,)),
    ("additive", "additive_tick", (_A,) * 3),
    ("sensors", "sensors_tick", (_A, "f8[:, :]", _A) + _F8 * 3 + (_A,)),
    ("estimator", "estimator_tick", (_A,) * 3),
    ("estimator", "height_model", _F8 * 3 + ("f8[:, :]",) * 2),
    ("estimator", "airspeed_model", _F8 * 3 + ("f8[:, :]",) * 2),
    ("estimator", "sensor_row", (_A,) * 3),
    ("battery", "cell_ocv", _F8),
    ("battery", "pack_current", _F8 * 3),
    ("battery", "disk_power_w", _F8 * 5),
    ("battery", "battery_tick", (_A,) + _F8 * 4 + ("b1",)),
    ("battery", "battery_row", (_A, _A)),
    ("fence", "inside_polygon", (_A, "i8", "i8", "f8", "f8")),
    ("fence", "fence_breaches", (_A,) + _F8 * 3),
    ("fence", "fence_tick", (_A,) + _F8 * 3),
    ("nav", "l1_distance", _F8 * 3),
    ("nav", "l1_line", _F8 * 12),
    ("nav", "l1_circle", _F8 * 11),
    ("nav", "nav_tick", (_A,) + _F8 * 6 + ("b1",)),
    ("nav", "score_add", (_A, "f8", "f8", "b1", "f8")),
    ("reference", "schedule_value", (_A, "f8")),
    ("reference", "reference_tick", (_A,) * 3 + ("f8[:, :]", _A, "f8[:, :]", _A, "f8", "f8")),
    ("row", "position_ne", _F8 * 5),
    ("row", "row_head", (_A, _A, _A) + _F8 * 12),
    ("wind", "wind_sum", (_A, "f8")),
    ("wind", "wind_vector", _F8 * 6),
    ("metrics", "metrics_sample", (_A, _A) + _F8 * 5 + ("b1", "f8", "f8")),
    ("metrics", "count_tick", (_A, "b1", "b1")),
    ("metrics", "metrics_block", ("f8[:, :]", "i8", "i8", _A, _A, "f8", "f8")),
)
#: Exports that release the GIL around the call, as numba's ``nogil=True`` does under the JIT:
#: the CSV writer's background thread formats while a burst flies (a burst calls no Python:
#: JSBSim through its C++, arrays only).
NOGIL = frozenset({"format_block", "fly_burst"})


def sources() -> dict[str, bytes]:
    """What the native module is compiled from: path (relative to the package) → contents,
    in a fixed order."""
    files = sorted(p.relative_to(_PKG).as_posix() for pkg in SOURCE_PACKAGES
                   for p in (_PKG / pkg).rglob("*.py"))
    return {rel: (_PKG / rel).read_bytes() for rel in [*files, BUILDER]}


def build_key_versions() -> tuple[str, ...]:
    """The numba, llvmlite, numpy and Python versions and the platform, as strings."""
    import numpy

    return (package_version("numba"), package_version("llvmlite"), numpy.__version__,
            sys.version, sys.implementation.cache_tag, sys.platform, platform.machine(),
            importlib.machinery.EXTENSION_SUFFIXES[0])


@cache
def build_key() -> str:
    """The key of this installation: :func:`~autopilot.core.compile.key_of` the
    :func:`sources` and :func:`build_key_versions`."""
    return key_of(sources(), build_key_versions())


def module_path(key: str | None = None) -> Path:
    """The module file of ``key`` (default: this process's key)."""
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    return cache_dir() / f"{MODULE_NAME}-{(key or build_key())[:32]}{suffix}"


def import_file(path: Path) -> ModuleType:
    """Import the extension module at ``path`` (raises ImportError/OSError)."""
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    if spec is None or spec.loader is None:  # pragma: no cover - an extension path always has
        raise ImportError(f"cannot load {path}")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def missing_exports(mod: ModuleType) -> list[str]:
    """The :data:`EXPORTS` that ``mod`` lacks."""
    return [name for _, name, _ in EXPORTS if not hasattr(mod, name)]


def jit_cache_dir() -> Path:
    """Where numba's JIT caches the tick functions: a folder of this source key, in the
    package's ``__pycache__`` (else, when the package is read-only, in :func:`cache_dir`).
    numba keys each function's cache on its own file's stamp, yet a cached function carries
    its callees from other files compiled in: a folder per key makes an edit of any tick
    source a new cache for every function."""
    name = f"numba-{build_key()[:20]}"
    return _PKG / "__pycache__" / name if os.access(_PKG, os.W_OK) else cache_dir() / name


def compiler(**jit_options: Any) -> tuple[Callable[[Any], Any], str]:
    """How this process compiles the functions of the tick modules: ``(compile, mode)``.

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
    if mode == "jit" and not os.environ.get("NUMBA_CACHE_DIR"):
        config.CACHE_DIR = str(jit_cache_dir())  # type: ignore[attr-defined]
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
            mod = import_file(path)
            missing = missing_exports(mod)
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


# ---------------------------------------------------------------------------------------------
# The cache's records of builds (the builder, autopilot.aot.native, writes them too)


def record_path(key: str) -> Path:
    """A build's record: why it failed, or that it started and has not finished."""
    return cache_dir() / f"{MODULE_NAME}-{key[:32]}.failed"


def reported_path(key: str) -> Path:
    """Exists once a failed build of ``key`` has been reported to someone."""
    return cache_dir() / f"{MODULE_NAME}-{key[:32]}.reported"


def lock_path(key: str) -> Path:
    """The file whose ``flock`` serialises the builds of ``key``."""
    return cache_dir() / f"{MODULE_NAME}-{key[:32]}.lock"


@contextlib.contextmanager
def locked(key: str, blocking: bool) -> Iterator[bool]:
    """Hold the build lock of ``key`` (yields False when ``blocking`` is False and another
    process holds it).  flock is released by the kernel if the holder dies."""
    cache_dir().mkdir(parents=True, exist_ok=True)
    with open(lock_path(key), "a") as fh:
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


def building(key: str) -> bool:
    """Whether a process holds the build lock of ``key`` now."""
    try:
        with locked(key, blocking=False) as got:
            return not got
    except OSError:
        return False


def build_in_background() -> None:
    """At the exit of a run on the JIT: start one detached, niced build of this key's module
    (``python -m autopilot.aot.native build --background``) unless it is built or was
    attempted already (no retry every run), or say once, in one line, why an earlier
    background build failed.  Never raises."""
    try:
        key = build_key()
        if module_path(key).is_file():
            return
        cache_dir().mkdir(parents=True, exist_ok=True)
        rec = record_path(key)
        try:  # claim the attempt: of the processes ending together (a pool), one starts it
            fd = os.open(rec, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            _report_failure_once(key)
            return
        with os.fdopen(fd, "w") as fh:
            fh.write(f"a background build started at {time.strftime('%Y-%m-%d %H:%M:%S')} "
                     "did not finish; `flywing kernel build` tries again\n")
        subprocess.Popen([sys.executable, "-m", "autopilot.aot.native", "build",
                          "--background"],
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
    rec = record_path(key)
    started = not rec.read_text().startswith("build failed")
    if started and (time.time() - rec.stat().st_mtime < DEAD_BUILD_S or building(key)):
        return
    try:
        os.close(os.open(reported_path(key), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return
    why = record_path(key).read_text().strip()
    print(f"flywing: the native kernel is not built, flights use numba's JIT: {why}",
          file=sys.stderr)
