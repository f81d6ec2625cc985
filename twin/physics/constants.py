"""Physical constants the models share, each written once."""

G = 9.81
"""Gravity (m/s^2): the paper's value, used by every model (docs/physics.md, "Conventions")."""
