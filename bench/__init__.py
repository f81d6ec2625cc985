"""Benchmarks, run from the repository's root as ``python -m bench.bench_x`` (bench/README.md):
a package, so that they import ``tests.support`` and each other with no path set by hand."""
