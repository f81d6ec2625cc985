"""Key naming: every key of a twin is ``tethertwin/<twin-id>/<suffix>``."""

from __future__ import annotations

ROOT = "tethertwin"

_FORBIDDEN_IN_ID = set("/*$?#") | set(" \t\n")


def check_twin_id(twin_id: str) -> str:
    """Return ``twin_id`` if it is a single, non-wild key chunk; else raise ValueError."""
    if not twin_id or _FORBIDDEN_IN_ID & set(twin_id):
        raise ValueError(f"twin id must be one non-empty key chunk without /*$?#, got {twin_id!r}")
    return twin_id


def key(twin_id: str, suffix: str) -> str:
    """Full key ``tethertwin/<twin_id>/<suffix>``; ``suffix`` may hold wildcards (* or **)."""
    check_twin_id(twin_id)
    if not suffix or suffix.startswith("/") or suffix.endswith("/") or "//" in suffix:
        raise ValueError(f"key suffix must be chunks separated by single '/', got {suffix!r}")
    return f"{ROOT}/{twin_id}/{suffix}"


def suffix_of(twin_id: str, full_key: str) -> str:
    """Inverse of :func:`key`: ``tethertwin/<twin_id>/usv/state`` -> ``usv/state``."""
    prefix = f"{ROOT}/{check_twin_id(twin_id)}/"
    if not full_key.startswith(prefix) or len(full_key) == len(prefix):
        raise ValueError(f"{full_key!r} is not a key of twin {twin_id!r}")
    return full_key[len(prefix) :]
