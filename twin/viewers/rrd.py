"""Recordings into Rerun: MCAP -> Rerun (``twin replay``).

``twin replay`` reads a recording (every file of a rotated one), turns each key into columns
and sends them to Rerun in bulk (``send_columns``: one call per entity, not one per sample),
through :mod:`twin.viewers.scene` (entities, styles and blueprint shared with the
live viewer, ``twin viewer``), all on a ``sim_time`` timeline. Back onto Zenoh is
:mod:`twin.commands.play`.
"""

from __future__ import annotations

import time
from pathlib import Path

from twin import recording
from twin.viewers import scene as rerun_scene
from twin.viewers.layout import blueprint

APP_ID, TIMELINE = rerun_scene.APP_ID, rerun_scene.TIMELINE
Columns = rerun_scene.Columns
reference_shapes = rerun_scene.reference_shapes

# -- reading a recording into columns -------------------------------------------------------


def load(path: str | Path) -> Columns:
    """Decode the keys ``twin replay`` shows, from every file of the recording at ``path``."""
    files = recording.recording_parts(path)
    if not files:
        raise FileNotFoundError(path)
    return load_files(files)


def load_files(files: list[Path], dedup: recording.Dedup | None = None) -> Columns:
    """Decode the keys ``twin replay`` shows from these files (one segment at a time is
    what :func:`convert` does, which bounds memory for long rotated recordings); ``dedup``
    carries what earlier segments held, so a message in two of them is shown once."""
    raw: dict[str, list[bytes]] = {k: [] for k in rerun_scene.WANTED}
    n = 0
    for topic, _log_time, data in recording.iter_payloads(
        files, time_order=False, topics=set(rerun_scene.WANTED), dedup=dedup
    ):
        raw[topic].append(data)
        n += 1
    by_key = {}
    for k, cls in rerun_scene.WANTED.items():
        by_key[k] = rerun_scene.decoded(cls, raw.pop(k))
    cols = rerun_scene.columns_of(by_key, recording.run_info(files[0])[0])
    cols.messages = n
    return cols


def convert(
    path: str | Path,
    *,
    save: str | Path | None = None,
    connect: str | None = None,
    recording_id: str | None = None,
) -> tuple[Columns, dict[str, int], float]:
    """Load a recording and send it to Rerun (an .rrd file and/or a gRPC URL).

    Returns the (last file's) columns with the message count and events of all files, rows
    per entity and the wall time it took (s).
    """
    import rerun as rr

    started = time.perf_counter()
    files = recording.recording_parts(path)
    if not files:
        raise FileNotFoundError(path)
    recording.require_mcap(files[0])
    recording.require_twin(files[0])
    dedup = recording.Dedup()
    cols = load_files(files[:1], dedup)
    rid = recording_id or f"{Path(path).stem}"
    rec = rr.RecordingStream(APP_ID, recording_id=rid, send_properties=False)
    bp = blueprint(cols)
    sinks = []
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(save)))
    if connect is not None:
        sinks.append(rr.GrpcSink(connect))
    rec.set_sinks(*sinks, default_blueprint=bp)
    rerun_scene.log_styles(rec)
    run = cols.run
    if run:
        rec.send_recording_name(
            f"{run.get('scenario', '?')} seed {run.get('seed', '?')} ({Path(path).name})"
        )
        epoch = recording.epoch_of(run)
        if epoch:
            rec.send_recording_start_time_nanos(epoch)
    # A rotated recording goes one file at a time, with its neighbours for the boundaries.
    sent: dict[str, int] = {}
    messages = 0
    events: list[tuple[float, int, int, str, str]] = []
    before: Columns | None = None
    for i in range(len(files)):
        after = load_files([files[i + 1]], dedup) if i + 1 < len(files) else None
        messages += cols.messages
        events += cols.events
        for entity, rows in rerun_scene.send(cols, rec, before, after).items():
            sent[entity] = sent.get(entity, 0) + rows
        before, cols = cols, after
    cols = before
    cols.messages, cols.events = messages, events
    rec.flush()
    rec.disconnect()
    return cols, sent, time.perf_counter() - started
