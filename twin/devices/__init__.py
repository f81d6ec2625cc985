"""Bridges between the twin and real devices: :mod:`.mavlink` (a flight controller)."""
