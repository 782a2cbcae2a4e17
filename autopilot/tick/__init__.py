"""The per-tick arithmetic that is compiled: named array layouts and the compiled laws
(:mod:`~autopilot.tick.kernel`), TECS's pitch loop (:mod:`~autopilot.tick.tecs`), the plant's
and the truth's per-tick terms (:mod:`~autopilot.tick.plant_terms`), the CSV row formatter
(:mod:`~autopilot.tick.csvformat`), the burst that flies many ticks without returning to
Python (:mod:`~autopilot.tick.step`) and its calls into JSBSim's C++
(:mod:`~autopilot.tick._cxx_calls`).  Which compiled form runs (native module, numba's JIT or
plain Python) is :mod:`~autopilot.tick.native`'s choice."""
