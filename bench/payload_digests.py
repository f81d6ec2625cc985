"""sha256 of every data payload of the packaged scenarios, run in process: proof that a change
moved no result.

    python -m bench.payload_digests [--ticks 3000] [--json PATH] [--against PATH]

Each packaged scenario (``twin/scenarios/*.toml``) runs ``--ticks`` ticks with
``twin.coordinator.inproc.run`` and a tap; per key, the sha256 of its payloads in the order put
(the ``state/*`` checkpoints included; ``clock``, ``ack/*``, ``health/*`` and ``events`` left
out: they carry wall times and counters, not results). ``--against`` compares with a JSON
written earlier by ``--json`` and exits 1 on any difference, naming the keys.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

from twin.contract import scenario
from twin.coordinator import inproc

_LEFT_OUT = ("clock", "events")
_LEFT_OUT_PREFIX = ("ack/", "health/")


def digests(name: str, ticks: int) -> dict[str, str]:
    """Per key, sha256 (hex) of the payloads of ``ticks`` ticks of scenario ``name``."""
    sc = scenario.load(name)
    sc = sc.with_run(duration_s=ticks / sc.run.rate_hz)
    hashes: dict[str, hashlib._Hash] = {}
    counts: dict[str, int] = {}

    def tap(suffix: str, payload: bytes) -> None:
        if suffix in _LEFT_OUT or suffix.startswith(_LEFT_OUT_PREFIX):
            return
        if suffix not in hashes:
            hashes[suffix], counts[suffix] = hashlib.sha256(), 0
        hashes[suffix].update(len(payload).to_bytes(4, "little") + payload)
        counts[suffix] += 1

    inproc.run(sc, tap=tap)
    return {k: f"{hashes[k].hexdigest()} n={counts[k]}" for k in sorted(hashes)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ticks", type=int, default=3000)
    p.add_argument("--json", metavar="PATH", help="write the digests as JSON")
    p.add_argument("--against", metavar="PATH", help="compare with an earlier --json")
    args = p.parse_args()
    out = {name: digests(name, args.ticks) for name in scenario.packaged()}
    for name, keys in out.items():
        for key, h in keys.items():
            print(f"{name:12s} {key:24s} {h}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    if args.against:
        old = json.loads(Path(args.against).read_text())
        bad = [
            f"{n} {k}"
            for n in sorted(set(old) | set(out))
            for k in sorted(set(old.get(n, {})) | set(out.get(n, {})))
            if old.get(n, {}).get(k) != out.get(n, {}).get(k)
        ]
        print("differ: " + ", ".join(bad) if bad else f"all equal to {args.against}")
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
