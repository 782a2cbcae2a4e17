"""The bottom layer: frames and units (:mod:`~autopilot.core.frames`,
:mod:`~autopilot.core.units`), the messages that pass between parts
(:mod:`~autopilot.core.messages`), the row's signals (:mod:`~autopilot.core.signals`), the
parameter table (:mod:`~autopilot.core.parameters`), the interface every flight sink
implements (:mod:`~autopilot.core.sink`), the checks of paths a command writes
(:mod:`~autopilot.core.paths`) and the compiled/interpreted switch
(:mod:`~autopilot.core.compile`).  It imports nothing of flywing above it."""
