"""tethertwin: a digital twin of a tethered UAV above a heaving unmanned surface vehicle."""

__version__ = "0.1.0"
