"""What a run leaves behind (docs/run-output.md): the record of a run (``recording``), its
metrics, ``metrics.json`` and ``timeseries.csv`` (``run_files``), the figures (``plots``), the
page that shows them (``run_index``), and the progress line while it flies (``progress``)."""
