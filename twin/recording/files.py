"""Where a recording lives: file names, the segments of a rotated one, the target check.

A recording is its first file ``<stem>.mcap`` and, rotated (``--rotate-s``) or continued by
a restarted recorder, the segments ``<stem>.001.mcap``, ``<stem>.002.mcap``, ...
(:func:`segment_path`); :func:`recording_files` lists those that exist, in order.
:func:`check_target` says, before a run starts, whether ``--record`` can be written.
"""

from __future__ import annotations

import tempfile
from datetime import UTC, datetime
from pathlib import Path


def default_file(directory: str | Path, scenario_name: str, twin_id: str = "default") -> Path:
    """A fresh file name in ``directory``: ``<scenario>-<twin>-<UTC yyyymmdd-hhmmss>.mcap``."""
    directory = Path(directory)
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    stem = f"{scenario_name}-{twin_id}-{stamp}"
    path = directory / f"{stem}.mcap"
    n = 1
    while path.exists():
        path = directory / f"{stem}-{n}.mcap"
        n += 1
    return path


def resolve_output(record: str | Path, scenario_name: str, twin_id: str = "default") -> Path:
    """``--record PATH``: a ``.mcap`` file as given, anything else a directory for a new file."""
    path = Path(record)
    if path.suffix == ".mcap":
        return path
    return default_file(path, scenario_name, twin_id)


def segment_path(first: Path, index: int) -> Path:
    """File ``index`` of a rotated recording: the first as given, then ``<stem>.001.mcap``..."""
    first = Path(first)
    return first if index == 0 else first.with_name(f"{first.stem}.{index:03d}{first.suffix}")


def recording_files(first: str | Path) -> list[Path]:
    """The files of a (possibly rotated) recording, in order, starting from its first file."""
    first = Path(first)
    files = [first] if first.exists() else []
    index = 1
    while segment_path(first, index).exists():
        files.append(segment_path(first, index))
        index += 1
    return files


def next_segment(first: str | Path) -> int:
    """The index of the first segment file of the recording that does not exist yet."""
    index = 0
    while segment_path(first, index).exists():
        index += 1
    return index


def remove_segments(first: str | Path, start: int = 1) -> list[Path]:
    """Delete segment files ``start``, ``start + 1``, ... of a recording (before overwriting
    it, so an old run's later segments are not read as part of the new one)."""
    removed = []
    index = start
    while (path := segment_path(first, index)).exists():
        path.unlink()
        removed.append(path)
        index += 1
    return removed


class RecordingTargetError(ValueError):
    """A recording cannot be written where it was asked for (the message is one line)."""


def _check_writable(directory: Path) -> None:
    """Raise RecordingTargetError unless a file can be created in ``directory`` (or in the
    nearest existing parent, when it is yet to be made)."""
    probe = directory
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise RecordingTargetError(f"cannot record in {directory}: {probe} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise RecordingTargetError(f"cannot record in {directory}: {exc.strerror or exc}") from None


def check_target(path: str | Path, overwrite: bool = False) -> None:
    """Check, before a run starts, that a recording can be written at ``path``.

    ``path`` is what ``--record`` takes: a ``.mcap`` file, or a directory (made if missing)
    for a fresh file. Raises :class:`RecordingTargetError` with a one-line reason for a
    directory that cannot be written (read-only, no permission), a path that is neither a
    directory nor a regular ``.mcap`` file (``/dev/null``, ``/etc/passwd``, a directory
    named ``X.mcap``), and a ``.mcap`` file that exists unless ``overwrite``.
    """
    path = Path(path)
    if path.suffix != ".mcap":
        if path.exists() and not path.is_dir():
            raise RecordingTargetError(
                f"cannot record to {path}: it is neither a directory nor a .mcap file"
            )
        _check_writable(path)
        return
    if path.is_dir():
        raise RecordingTargetError(f"cannot record to {path}: it is a directory")
    if path.exists() or path.is_symlink():
        if not path.is_file():
            raise RecordingTargetError(f"cannot record to {path}: not a regular file")
        if not overwrite:
            raise RecordingTargetError(
                f"cannot record to {path}: the file exists (--overwrite replaces it)"
            )
    _check_writable(path.parent)
