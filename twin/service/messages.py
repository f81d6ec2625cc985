"""Small conversions between message fields and plain tuples."""

from __future__ import annotations

from twin.contract import msgs


def vec3(v: object) -> msgs.Vector3:
    """A Vector3 message from any 3-sequence (m, m/s, N...)."""
    x, y, z = v  # type: ignore[misc]
    return msgs.Vector3(x=float(x), y=float(y), z=float(z))


def xyz(v: msgs.Vector3) -> tuple[float, float, float]:
    """The components of a Vector3 message."""
    return (v.x, v.y, v.z)
