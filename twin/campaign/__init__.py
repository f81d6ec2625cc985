"""Many closed-loop missions over a matrix of scenario keys, on Dask (``twin campaign``,
twin/commands/campaign.py).

spec: the campaign file; run: the missions on a Dask cluster, results.parquet;
tables, figures: the report's per-cell tables and their PNGs; report: report.md from the
results; packaged/: the campaigns shipped.
"""
