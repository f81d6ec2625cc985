"""One module a process: each service of the twin, run as ``python -m twin.services.<name>``."""
