"""Monte-Carlo campaigns: many dispersed flights of a mission on Dask (``flywing campaign``).

:mod:`~autopilot.campaign.spec` reads a campaign file and makes each sample's mission,
:mod:`~autopilot.campaign.run` flies them on a Dask cluster into ``runs.parquet``,
:mod:`~autopilot.campaign.report` writes the summary, report and figures.  See
``docs/campaigns.md``.
"""
