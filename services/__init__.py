"""One module a process: each service of the twin, runnable as ``python -m services.<name>``."""
