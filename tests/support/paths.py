"""The repository's root: where the tests and benchmarks run the twin from and read its files."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
