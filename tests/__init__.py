"""The test suite: a package, so that its helpers import as ``tests.support`` from the tests
and from ``bench/`` (run from the repository's root: ``python -m bench.bench_x``)."""
