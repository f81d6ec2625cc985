"""What the tests (and ``bench/``) share, one module a job (docs/architecture.md's map):
:mod:`~tests.support.paths` (the repository's root), :mod:`~tests.support.cli` (``twin ARGS``
as a process), :mod:`~tests.support.bus` (a router, a twin id), :mod:`~tests.support.procs`
(finding a twin's processes), :mod:`~tests.support.burners` (a busy machine),
:mod:`~tests.support.faults` (the twin under test), and the rest by their names."""
