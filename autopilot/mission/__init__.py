"""Missions as data: the TOML mission file parsed and validated into typed records
(:mod:`~autopilot.mission.mission`) and the ground-station plan files it can load
(:mod:`~autopilot.mission.navfiles`)."""
