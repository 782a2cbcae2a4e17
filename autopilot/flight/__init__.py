"""One flight: the autopilot core that chains guidance, the longitudinal controller and the
lateral loop (:mod:`~autopilot.flight.autopilot`), the lockstep loop that steps the world and
the autopilot in ticks or compiled bursts (:mod:`~autopilot.flight.loop`), and the online
scores (:mod:`~autopilot.flight.metrics`, :mod:`~autopilot.flight.navmetrics`)."""
