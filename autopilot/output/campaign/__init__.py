"""Monte-Carlo campaigns: many dispersed flights of a mission on Dask (``flywing campaign``).

:mod:`~autopilot.output.campaign.spec` reads a campaign file and makes each sample's mission,
:mod:`~autopilot.output.campaign.run` flies them on a Dask cluster into ``runs.parquet``,
:mod:`~autopilot.output.campaign.report` writes the summary, report and figures.  See
``docs/campaigns.md``.
"""
