"""``twin campaign``: many closed-loop missions over a matrix of scenario keys, on Dask.

spec: the campaign file; run: the missions on a Dask cluster, results.parquet;
report: figures and report.md from the results; cli: the command line.
"""

from twin.commands.campaign import add_cli

__all__ = ["add_cli"]
