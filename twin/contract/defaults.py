"""Defaults every process agrees on, each written once (the scenario's, the tools')."""

RATE_HZ = 50.0
"""The twin's tick rate (Hz): the scenario's ``run.rate_hz`` and what tools assume without a
clock."""
