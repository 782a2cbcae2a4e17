"""The TECS baseline: its energy and pitch-rate law (:mod:`~autopilot.controllers.tecs.law`)
and its registration as the ``tecs`` controller (:mod:`~autopilot.controllers.tecs.registry`)."""
