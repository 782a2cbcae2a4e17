"""The paper's model as mathematics: the aircraft's parameters
(:mod:`~autopilot.model.params`), the longitudinal dynamics and their Lie derivatives
(:mod:`~autopilot.model.dynamics`, :mod:`~autopilot.model.lie`, generated
:mod:`~autopilot.model.lie_generated`) and the matrix exponential of the observers'
discretisation (:mod:`~autopilot.model.expm`).  Pure numpy; no simulator."""
