"""MCAP recording of a twin: the format, the writer, the reader, recovery and the audit.

A recording holds every message published under ``tethertwin/<twin-id>/`` exactly as it was
received (the payload bytes are never decoded and re-encoded), one MCAP channel per key:

- topic = the key suffix (``tether/state``, ``ack/winch``, ...), message encoding
  ``protobuf``, schema = the full ``FileDescriptorSet`` of ``tethertwin.proto`` named after
  the message (``tethertwin.v1.TetherState``), zstd-compressed chunks;
- log_time = publish_time = the run's start epoch (ns, wall clock when recording began) plus
  the message's own sim time (``header.sim_time_s``), so viewers show sim time on a wall-clock
  axis and a recording is ordered the way the twin experienced it; the MCAP ``sequence`` is
  ``header.seq`` (mod 2^32);
- metadata ``tethertwin.run`` (scenario, seed, mode, rate, twin id, versions, git revision,
  start epoch) at the start of every file, ``tethertwin.recorder`` (per-key received, written,
  sequence gaps, why the recording ended) at its end, and the scenario TOML as an attachment;
- derived Foxglove well-known messages for 3-D (see :class:`Foxglove3D`), so Foxglove and
  ``rerun FILE.mcap`` show the scene as it is.

Crash safety: the open chunk is closed and written out every ``flush_s`` (0.2 s by default),
so a SIGKILLed recorder loses at most that much; the file then lacks its summary and index
but reads with :func:`scan` (``twin info``) and is made whole by :func:`recover`
(``twin recover``). Long runs rotate into numbered files (``rotate_s`` of sim time each); a
file deleted or renamed mid-run is noticed within ``flush_s`` and the recording goes on in
the next segment, which names it (``tethertwin.lost``).

Readers take every layout the MCAP spec allows (chunked or not, zstd, lz4 or none, with or
without indexes, statistics, summary or CRCs), whoever wrote the file; a file from another
system is told apart (:mod:`~twin.recording.foreign`).

One module a job, bottom up (none imports one listed after it):

- :mod:`~twin.recording.format`: metadata names, header parsing, schemas, the run record;
- :mod:`~twin.recording.files`: file names, segments, the ``--record`` target check;
- :mod:`~twin.recording.seqs`: sequence accounting (stats, ranges, duplicates);
- :mod:`~twin.recording.foxglove_scene`: the derived Foxglove scene channels;
- :mod:`~twin.recording.writer`: :class:`Recorder`;
- :mod:`~twin.recording.stream`: :class:`FastReader`, records past damage;
- :mod:`~twin.recording.reader`: scans, payloads and run info of a recording;
- :mod:`~twin.recording.foreign`: files from other systems, told apart and described;
- :mod:`~twin.recording.recover`: ``twin recover``;
- :mod:`~twin.recording.audit`: is a run's recording complete?

Call sites read ``from twin import recording`` and ``recording.scan(...)``. Recordings back
out, on top of these and imported only by their commands (they load Rerun or Zenoh):
:mod:`~twin.viewers.scene` (decoded messages -> Rerun, shared with ``twin viewer``),
:mod:`~twin.viewers.rrd` (``twin replay``) and :mod:`~twin.commands.play` (``twin play``).
"""

from twin.recording.audit import audit, describe_audit, recorded_per_service
from twin.recording.files import (
    RecordingTargetError,
    being_written,
    check_target,
    default_file,
    next_segment,
    recording_files,
    remove_segments,
    resolve_output,
    segment_path,
)
from twin.recording.foreign import NotTwinRecordingError, holdings, is_foreign, require_twin
from twin.recording.format import (
    BEFORE_METADATA,
    FOXGLOVE_PREFIX,
    LOST_METADATA,
    RECORDER_METADATA,
    RECOVERED_METADATA,
    RUN_METADATA,
    describe_lost,
    epoch_of,
    git_revision,
    parse_header,
    plausible_time,
    run_metadata,
    schema_data,
)
from twin.recording.foxglove_scene import (
    SCENE_HZ,
    SEA_PATCH_M,
    TOPIC_SCENE,
    TOPIC_TETHER_POINTS,
    TOPIC_TRANSFORMS,
    WIND_ARROW_M_PER_MPS,
    Foxglove3D,
)
from twin.recording.reader import (
    ChannelScan,
    Dedup,
    RecordingScan,
    Scan,
    iter_payloads,
    recording_epoch_ns,
    recording_parts,
    run_info,
    scan,
    scan_recording,
)
from twin.recording.recover import recover
from twin.recording.seqs import EarlySources, KeyCounts, SeqBook, SeqRanges, SeqStats
from twin.recording.stream import MAGIC, Damage, FastReader, NotMcapError, require_mcap
from twin.recording.writer import FLUSH_S, Recorder

__all__ = [
    "BEFORE_METADATA",
    "FLUSH_S",
    "FOXGLOVE_PREFIX",
    "LOST_METADATA",
    "MAGIC",
    "RECORDER_METADATA",
    "RECOVERED_METADATA",
    "RUN_METADATA",
    "SCENE_HZ",
    "SEA_PATCH_M",
    "TOPIC_SCENE",
    "TOPIC_TETHER_POINTS",
    "TOPIC_TRANSFORMS",
    "WIND_ARROW_M_PER_MPS",
    "ChannelScan",
    "Damage",
    "Dedup",
    "EarlySources",
    "FastReader",
    "Foxglove3D",
    "KeyCounts",
    "NotMcapError",
    "NotTwinRecordingError",
    "Recorder",
    "RecordingScan",
    "RecordingTargetError",
    "Scan",
    "SeqBook",
    "SeqRanges",
    "SeqStats",
    "audit",
    "being_written",
    "check_target",
    "default_file",
    "describe_audit",
    "describe_lost",
    "epoch_of",
    "git_revision",
    "holdings",
    "is_foreign",
    "iter_payloads",
    "next_segment",
    "parse_header",
    "plausible_time",
    "recorded_per_service",
    "recording_epoch_ns",
    "recording_files",
    "recording_parts",
    "recover",
    "remove_segments",
    "require_mcap",
    "require_twin",
    "resolve_output",
    "run_info",
    "run_metadata",
    "scan",
    "scan_recording",
    "schema_data",
    "segment_path",
]
