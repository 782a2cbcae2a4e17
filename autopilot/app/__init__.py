"""The applications: the ``flywing`` command line (:mod:`~autopilot.app.cli`), the live
MAVLink vehicle (:mod:`~autopilot.app.serve`), the documents it prints
(:mod:`~autopilot.app.docs`) and where it finds the repository's files
(:mod:`~autopilot.core.paths`).  The top layer: nothing below imports it."""
