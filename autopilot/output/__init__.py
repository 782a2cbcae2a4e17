"""What a flight leaves behind: the runner that flies a mission and writes its files
(:mod:`~autopilot.output.runner`), rows and their formats (:mod:`~autopilot.output.rowlog`,
:mod:`~autopilot.tick.csvformat`), sinks (CSV, Parquet, Rerun, the web viewer:
:mod:`~autopilot.output.sinks`), reports, batches and Monte-Carlo campaigns
(:mod:`~autopilot.output.report`, :mod:`~autopilot.output.batch`,
:mod:`~autopilot.output.campaign`)."""
