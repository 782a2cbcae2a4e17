"""The paper's four schemes: HSMO (Levant differentiators) and ESO observers
(:mod:`~autopilot.controllers.paper.hsmo`, :mod:`~autopilot.controllers.paper.eso`),
the CCNTSM and CNDI laws (:mod:`~autopilot.controllers.paper.ccntsm`,
:mod:`~autopilot.controllers.paper.cndi`), their gains, the observer-plus-law
:mod:`~autopilot.controllers.paper.scheme`, and their registration
(:mod:`~autopilot.controllers.paper.registry`)."""
