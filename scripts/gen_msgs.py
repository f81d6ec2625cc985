#!/usr/bin/env python3
"""Regenerate the Python protobuf code in ``twin/contract/msgs/`` from ``schemas/*.proto``.

Usage::

    python scripts/gen_msgs.py           # rewrite *_pb2.py and *_pb2.pyi in twin/msgs and the kit
    python scripts/gen_msgs.py --check   # exit 1 if the committed files are stale

It also copies into the kit, which must not import the twin, the two modules it shares with
the twin: ``twin/contract/topology.py`` (who publishes and reads each key, pure data) and
``twin/bus/lifecycle.py`` (the endpoint file, ``StopFlag``: standard library only).

The generator is ``grpc_tools.protoc`` (pinned through the ``test`` extra), run with
``--proto_path=schemas`` so a file ``schemas/tethertwin.proto`` becomes module
``tethertwin_pb2``. Tests call :func:`generate` into a temporary directory and compare the
result byte for byte with the committed files.
"""

from __future__ import annotations

import argparse
import filecmp
import sys
import tempfile
from importlib import resources
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCHEMA_DIR = ROOT / "schemas"
OUT_DIR = ROOT / "twin" / "contract" / "msgs"
KIT_DIR = ROOT / "kit" / "src" / "tethertwin_msgs"
#: The provider kit (kit/, package tethertwin-msgs) carries the same generated module.
OUT_DIRS = (OUT_DIR, KIT_DIR)
#: Files the kit carries as copies of the twin's (source -> copy).
COPIES = {
    ROOT / "twin" / "contract" / "topology.py": KIT_DIR / "topology.py",
    ROOT / "twin" / "bus" / "lifecycle.py": KIT_DIR / "lifecycle.py",
}
# Only these generated files are managed here; anything else in twin/msgs is hand-written.
GENERATED_SUFFIXES = ("_pb2.py", "_pb2.pyi")


def proto_files(schema_dir: Path = SCHEMA_DIR) -> list[Path]:
    """The .proto files to compile, relative to ``schema_dir``, in a stable order."""
    files = sorted(p.relative_to(schema_dir) for p in schema_dir.rglob("*.proto"))
    if not files:
        raise FileNotFoundError(f"no .proto files under {schema_dir}")
    return files


def generate(out_dir: Path, schema_dir: Path = SCHEMA_DIR) -> list[Path]:
    """Compile every schema into ``out_dir``; return the generated files (sorted).

    Raises RuntimeError when protoc reports an error.
    """
    from grpc_tools import protoc  # imported here: only the generator needs grpcio-tools

    out_dir.mkdir(parents=True, exist_ok=True)
    # The well-known types (google/protobuf/*.proto) ship inside grpc_tools.
    wkt = resources.files("grpc_tools") / "_proto"
    args = [
        "protoc",
        f"--proto_path={schema_dir}",
        f"--proto_path={wkt}",
        f"--python_out={out_dir}",
        f"--pyi_out={out_dir}",
        *(str(p) for p in proto_files(schema_dir)),
    ]
    rc = protoc.main(args)
    if rc != 0:
        raise RuntimeError(f"protoc failed with exit code {rc}: {' '.join(args)}")
    return sorted(p for p in out_dir.rglob("*") if p.name.endswith(GENERATED_SUFFIXES))


def stale_files(out_dir: Path = OUT_DIR, schema_dir: Path = SCHEMA_DIR) -> list[str]:
    """Generated files (relative paths) that differ from, or are missing in, ``out_dir``."""
    with tempfile.TemporaryDirectory() as tmp:
        fresh_dir = Path(tmp)
        stale = []
        for fresh in generate(fresh_dir, schema_dir):
            rel = fresh.relative_to(fresh_dir)
            committed = out_dir / rel
            if not committed.exists() or not filecmp.cmp(fresh, committed, shallow=False):
                stale.append(str(rel))
        return stale


def stale_copies() -> list[str]:
    """Copies in :data:`COPIES` that differ from their source (relative paths)."""
    return [
        str(copy.relative_to(ROOT))
        for source, copy in COPIES.items()
        if not copy.exists() or not filecmp.cmp(source, copy, shallow=False)
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="only compare; exit 1 if the code is stale"
    )
    args = parser.parse_args(argv)
    if args.check:
        stale = [f"{d.relative_to(ROOT)}/{name}" for d in OUT_DIRS for name in stale_files(d)]
        stale += stale_copies()
        if stale:
            print("stale generated code (run scripts/gen_msgs.py):", *stale, sep="\n  ")
            return 1
        print("generated code is current")
        return 0
    for out_dir in OUT_DIRS:
        for path in generate(out_dir):
            print(f"wrote {path.relative_to(ROOT)}")
    for source, copy in COPIES.items():
        copy.write_bytes(source.read_bytes())
        print(f"wrote {copy.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
