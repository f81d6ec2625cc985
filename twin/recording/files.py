"""Where a recording lives: file names, segments, the target check, whether a file moved.

A recording is its first file ``<stem>.mcap`` and, rotated (``--rotate-s``) or continued by
a restarted recorder, the segments ``<stem>.001.mcap``, ``<stem>.002.mcap``, ...
(:func:`segment_path`); :func:`recording_files` lists those that exist, in order.
:func:`check_target` says, before a run starts, whether ``--record`` can be written;
:func:`whereabouts` whether an open file was deleted or renamed, and :func:`being_written`
whether some process is still writing one.
"""

from __future__ import annotations

import os
import re
import tempfile
import time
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


def _segments(first: Path) -> dict[int, Path]:
    """The segment files (index >= 1) of a recording that exist, by index, also past a
    missing one (a segment deleted mid-run: the recorder writes on in the next)."""
    pattern = re.compile(rf"{re.escape(first.stem)}\.(\d{{3,}}){re.escape(first.suffix)}")
    try:
        names = os.listdir(first.parent)
    except OSError:
        return {}
    found = {}
    for name in names:
        m = pattern.fullmatch(name)
        if m and int(m[1]) and segment_path(first, int(m[1])).name == name:
            found[int(m[1])] = first.parent / name
    return dict(sorted(found.items()))


def recording_files(first: str | Path) -> list[Path]:
    """The files of a (possibly rotated) recording, in order, starting from its first file."""
    first = Path(first)
    return ([first] if first.exists() else []) + list(_segments(first).values())


def next_segment(first: str | Path) -> int:
    """The index of the segment after the recording's last file (0 if it has none)."""
    first = Path(first)
    segments = _segments(first)
    if segments:
        return max(segments) + 1
    return 1 if first.exists() else 0


def remove_segments(first: str | Path, start: int = 1) -> list[Path]:
    """Delete segment files ``start``, ``start + 1``, ... of a recording (before overwriting
    it, so an old run's later segments are not read as part of the new one)."""
    removed = []
    for index, path in _segments(Path(first)).items():
        if index >= start:
            path.unlink()
            removed.append(path)
    return removed


def whereabouts(fd: int, path: Path) -> str | None:
    """Where the file open as ``fd`` is now: None while ``path`` still names it, "" once it
    is deleted, else its name now ("?" where /proc cannot say)."""
    mine = os.fstat(fd)
    try:
        there = os.stat(path)
    except FileNotFoundError:
        there = None
    if there is not None and (there.st_dev, there.st_ino) == (mine.st_dev, mine.st_ino):
        return None
    if mine.st_nlink == 0:
        return ""
    try:
        return os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        return "?"


#: A file modified this recently (s) whose writer /proc cannot show is watched for growth.
RECENT_S = 5.0


def being_written(path: str | Path, wait_s: float = 0.5) -> str:
    """Why the file at ``path`` is still being written ("" when that is not seen): a live
    process holds it open for writing (its /proc/PID/fd, on Linux), or, where some
    processes cannot be looked into, it grew within ``wait_s`` (only if modified lately)."""
    st = os.stat(path)
    blind = False
    try:
        pids = [p for p in os.listdir("/proc") if p.isdigit()]
    except OSError:
        pids, blind = [], True
    for pid in pids:
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except PermissionError:
            blind = True
            continue
        except OSError:  # it ended meanwhile
            continue
        if any(_writes(pid, fd, st) for fd in fds):
            return f"process {pid} ({_command(pid)}) holds it open for writing"
    if blind and time.time() - st.st_mtime < RECENT_S:
        time.sleep(wait_s)
        grown = os.stat(path).st_size - st.st_size
        if grown:
            return f"it grew by {grown} bytes in {wait_s:g} s"
    return ""


def _writes(pid: str, fd: str, st: os.stat_result) -> bool:
    """Whether descriptor ``fd`` of process ``pid`` is the file ``st``, open for writing."""
    try:
        link = os.stat(f"/proc/{pid}/fd/{fd}")
        if (link.st_dev, link.st_ino) != (st.st_dev, st.st_ino):
            return False
        with open(f"/proc/{pid}/fdinfo/{fd}") as info:
            flags = next(int(line.split()[1], 8) for line in info if line.startswith("flags:"))
    except (OSError, StopIteration, ValueError):
        return False
    return flags & os.O_ACCMODE in (os.O_WRONLY, os.O_RDWR)


def _command(pid: str) -> str:
    """A process's command line, shortened."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            text = " ".join(f.read().replace(b"\0", b" ").decode(errors="replace").split())
    except OSError:
        return "?"
    return text if len(text) <= 60 else text[:57] + "..."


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
