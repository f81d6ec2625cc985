#!/usr/bin/env python3
"""Recorder and replay benchmark: real Zenoh, real processes, real files.

1. Recorder throughput. This process hosts the router and floods the twin's own message mix
   (a synthetic lockstep run: clock, the services' keys with 24-point tether shapes, acks,
   health, events) as fast as congestion control BLOCK lets it, to a fresh
   ``python -m twin.services.recorder`` process; the recorder's ``health/recorder`` reports give its
   steady rate (received per second of wall time), the file is read back to check that every
   message arrived (no sequence gap). For scale: the same payloads written by
   :class:`twin.recording.Recorder` in-process (no Zenoh), and the naive way (decode each payload
   and let mcap-protobuf-support's writer re-encode it).
2. Replay conversion of one hour of data (50 Hz): a synthetic recording written through the
   recorder's own code path, then ``twin info``'s scan and ``twin replay --save`` timed, beside
   ``rerun mcap convert`` (Rerun's own importer, Rust; no blueprint, no derived plots) on the
   same file.

Usage: python -m bench.bench_recorder [--seconds 600] [--hours 1.0] [--skip-replay] [--json P]
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

from tests.support import synthetic  # the synthetic run, shared with the tests
from tests.support.paths import ROOT
from twin import recording
from twin.bus.endpoints import loopback_endpoint
from twin.bus.lifecycle import StopFlag
from twin.bus.session import start_router
from twin.contract import msgs
from twin.viewers import rerun_process
from twin.viewers import rrd as replay


def recorder_throughput(seconds: float, workdir: Path, foxglove: bool) -> dict:
    """Flood a recorder process with ``seconds`` of synthetic run; returns the figures."""
    payloads = list(synthetic.synthetic_messages(seconds))
    twin_id = f"bench-rec-{uuid.uuid4().hex[:6]}"
    endpoint = loopback_endpoint()
    out = workdir / f"flood-{'fox' if foxglove else 'raw'}.mcap"
    stop = StopFlag()
    health: queue.SimpleQueue[tuple[float, int]] = queue.SimpleQueue()
    with start_router([endpoint], twin_id=twin_id) as bus:
        bus.subscribe(
            "health/recorder",
            lambda _s, p: health.put((time.monotonic(), msgs.Health.FromString(p).received)),
        )
        cmd = [sys.executable, "-m", "twin.services.recorder", "--twin-id", twin_id]
        cmd += ["--connect", endpoint, "--scenario", "calm", "--record", str(out)]
        cmd += ["--flush-s", "0.2"] + ([] if foxglove else ["--no-foxglove"])
        proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            if not bus.wait_alive(["alive/recorder"], timeout_s=30):
                raise RuntimeError("the recorder did not come up")
            pubs = {}
            started = time.monotonic()
            for suffix, payload in payloads:
                pub = pubs.get(suffix)
                if pub is None:
                    pub = pubs[suffix] = bus.publisher(suffix)
                pub.put(payload)
                if stop:
                    break
            put_s = time.monotonic() - started
            proc.wait(timeout=120)
            exited = time.monotonic()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    reports = []
    while not health.empty():
        reports.append(health.get())
    # Steady rate: between the first and last report taken while the flood was on.
    during = [r for r in reports if started <= r[0] <= started + put_s + 0.5]
    steady = (
        (during[-1][1] - during[0][1]) / (during[-1][0] - during[0][0])
        if len(during) >= 2 and during[-1][0] > during[0][0]
        else float("nan")
    )
    s = recording.scan(out)
    twin = [c for c in s.channels.values() if not c.topic.startswith(recording.FOXGLOVE_PREFIX)]
    recorded = sum(c.messages for c in twin if c.topic != "health/recorder")
    return {
        "messages": len(payloads),
        "bytes": sum(len(p) for _, p in payloads),
        "foxglove": foxglove,
        "publish_s": put_s,
        "publish_rate": len(payloads) / put_s,
        "recorder_steady_rate": steady,
        # First put to the recorder's exit, less its 0.5 s quiet time after the stop.
        "end_to_end_rate": len(payloads) / max(exited - started - 0.5, 1e-9),
        "recorded": recorded,
        "gaps": sum(c.gaps for c in twin),
        "complete": s.complete,
        "file_mb": out.stat().st_size / 1e6,
    }


def writer_rates(seconds: float, workdir: Path) -> dict:
    """The same payloads through Recorder.write in-process, and decoded + re-encoded."""
    from mcap_protobuf.writer import Writer as ProtobufWriter

    payloads = list(synthetic.synthetic_messages(seconds))
    out = {}
    for fox in (False, True):
        path = workdir / f"inproc-{fox}.mcap"
        t = time.perf_counter()
        with recording.Recorder(path, foxglove=fox) as rec:
            for suffix, payload in payloads:
                rec.write(suffix, payload)
        out[f"recorder_write_rate{'_foxglove' if fox else ''}"] = len(payloads) / (
            time.perf_counter() - t
        )
    path = workdir / "reencode.mcap"
    t = time.perf_counter()
    with open(path, "wb") as f:
        w = ProtobufWriter(f)
        for suffix, payload in payloads:
            cls = msgs.message_type_for(suffix)
            m = cls.FromString(payload)
            ns = int(m.header.sim_time_s * 1e9)
            w.write_message(suffix, m, log_time=ns, publish_time=ns)
        w.finish()
    out["decode_reencode_rate"] = len(payloads) / (time.perf_counter() - t)
    return out


def replay_hour(hours: float, workdir: Path) -> dict:
    """Write ``hours`` of synthetic 50 Hz run, then time scan, replay and rerun's converter."""
    src = workdir / "hour.mcap"
    t = time.perf_counter()
    rec = synthetic.write_synthetic(src, duration_s=3600.0 * hours)
    write_s = time.perf_counter() - t
    t = time.perf_counter()
    s = recording.scan(src)
    scan_s = time.perf_counter() - t
    out = workdir / "hour.rrd"
    t = time.perf_counter()
    cols, sent, _ = replay.convert(src, save=out)
    convert_s = time.perf_counter() - t
    native = workdir / "hour-native.rrd"
    t = time.perf_counter()
    subprocess.run(
        [rerun_process.rerun_binary(), "mcap", "convert", str(src), "-o", str(native)],
        check=True,
        capture_output=True,
    )
    native_s = time.perf_counter() - t
    return {
        "hours": hours,
        "messages": s.messages,
        "twin_messages": rec.written,
        "mcap_mb": src.stat().st_size / 1e6,
        "synthetic_write_s": write_s,
        "scan_s": scan_s,
        "replay_convert_s": convert_s,
        "replay_messages_decoded": cols.messages,
        "rrd_rows": sum(sent.values()),
        "rrd_mb": out.stat().st_size / 1e6,
        "rerun_mcap_convert_s": native_s,
        "rerun_native_rrd_mb": native.stat().st_size / 1e6,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=600.0, help="sim seconds flooded (50 Hz)")
    p.add_argument("--hours", type=float, default=1.0, help="hours of data for the replay part")
    p.add_argument("--skip-replay", action="store_true")
    p.add_argument("--json", metavar="PATH")
    args = p.parse_args()
    results: dict = {"cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for fox in (False, True):
            r = recorder_throughput(args.seconds, work, foxglove=fox)
            results[f"zenoh_{'foxglove' if fox else 'raw'}"] = r
            print(
                f"recorder over Zenoh ({'with' if fox else 'without'} Foxglove 3-D): "
                f"{r['messages']} msgs ({r['bytes'] / 1e6:.0f} MB) published at "
                f"{r['publish_rate']:,.0f} msg/s, recorder steady {r['recorder_steady_rate']:,.0f}"
                f" msg/s, end to end {r['end_to_end_rate']:,.0f} msg/s; recorded "
                f"{r['recorded']}, gaps {r['gaps']}, complete {r['complete']}"
            )
        w = writer_rates(min(args.seconds, 200.0), work)
        results["in_process"] = w
        print(
            f"in process: Recorder.write {w['recorder_write_rate']:,.0f} msg/s "
            f"({w['recorder_write_rate_foxglove']:,.0f} with Foxglove 3-D); decode + "
            f"re-encode (mcap-protobuf-support) {w['decode_reencode_rate']:,.0f} msg/s: "
            f"x{w['recorder_write_rate'] / w['decode_reencode_rate']:.1f} for raw bytes"
        )
        if not args.skip_replay:
            r = replay_hour(args.hours, work)
            results["replay"] = r
            print(
                f"{r['hours']:g} h at 50 Hz: {r['messages']:,} messages, {r['mcap_mb']:.0f} MB "
                f"MCAP (written in {r['synthetic_write_s']:.1f} s); twin info scan "
                f"{r['scan_s']:.1f} s; twin replay --save {r['replay_convert_s']:.1f} s "
                f"({r['rrd_rows']:,} rows, {r['rrd_mb']:.0f} MB); rerun mcap convert "
                f"{r['rerun_mcap_convert_s']:.1f} s (ours takes "
                f"x{r['replay_convert_s'] / r['rerun_mcap_convert_s']:.2f} its time)"
            )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
