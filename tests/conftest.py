"""Settings of the whole suite."""

from __future__ import annotations

import os

# No test process starts a background build of the native kernel (autopilot/aot/native.py): the
# suite's processes must not start compilers on the shared cores.  A module already built in
# the user's cache is still loaded (its flights are bit-identical to the JIT's); the suite's
# own checks of the native module build one in a temporary cache (tests/test_native.py).
os.environ.setdefault("FLYWING_NATIVE", "nobuild")
