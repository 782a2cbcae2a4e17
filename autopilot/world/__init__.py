"""The world the autopilot flies in: the one place that talks to JSBSim
(:mod:`~autopilot.world.sim`, :mod:`~autopilot.world.plant`, :mod:`~autopilot.world.cxx`,
:mod:`~autopilot.world.properties`), the scenario's wind and faults
(:mod:`~autopilot.world.scenario`), the flight envelope (:mod:`~autopilot.world.envelope`),
the sensors (:mod:`~autopilot.world.sensors`) and the estimator that turns their readings
into a state estimate (:mod:`~autopilot.world.estimation`)."""
