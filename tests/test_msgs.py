"""The generated message code is current, the key table resolves, the descriptor set is whole."""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

import twin.contract.msgs as msgs
from tests.support.paths import ROOT
from twin.contract import topology


def _gen_msgs() -> ModuleType:
    spec = importlib.util.spec_from_file_location("gen_msgs", ROOT / "scripts" / "gen_msgs.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_generated_code_is_current(tmp_path: Path) -> None:
    gen = _gen_msgs()
    fresh = gen.generate(tmp_path)
    names = sorted(p.name for p in fresh)
    assert names == ["tethertwin_pb2.py", "tethertwin_pb2.pyi"]
    for out_dir in gen.OUT_DIRS:  # the twin's and the provider kit's copy
        for path in fresh:
            committed = out_dir / path.relative_to(tmp_path)
            assert committed.read_bytes() == path.read_bytes(), (
                f"{committed} is stale: run scripts/gen_msgs.py"
            )
        assert gen.stale_files(out_dir) == []
    assert gen.stale_copies() == [], "the kit's copies are stale: run scripts/gen_msgs.py"


def test_what_the_kit_copies_imports_only_the_standard_library() -> None:
    """The kit must not import the twin, nor need more than zenoh and protobuf: the modules
    it carries as copies (scripts/gen_msgs.py's COPIES) import the standard library alone."""
    for source in _gen_msgs().COPIES:
        tree = ast.parse(source.read_text())
        imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        imported |= {n.module or "." for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        outside = {m for m in imported if m.split(".")[0] not in sys.stdlib_module_names}
        assert not outside, f"{source.relative_to(ROOT)} imports {sorted(outside)}"


def test_every_proto_type_is_exported() -> None:
    fd = msgs.tethertwin_pb2.DESCRIPTOR
    for name in [*fd.message_types_by_name, *fd.enum_types_by_name]:
        assert name in msgs.__all__
        assert getattr(msgs, name) is getattr(msgs.tethertwin_pb2, name)


EXAMPLES = {
    "clock": msgs.Clock,
    "ack/winch": msgs.Ack,
    "ack/*": msgs.Ack,
    "usv/state": msgs.UsvState,
    "env/wind": msgs.WindState,
    "winch/command": msgs.WinchCommand,
    "winch/state": msgs.WinchState,
    "tether/state": msgs.TetherState,
    "uav/state": msgs.UavState,
    "uav/setpoint": msgs.UavSetpoint,
    "planner/reference": msgs.PlannerReference,
    "health/planner": msgs.Health,
    "health/*": msgs.Health,
    "state/winch": msgs.Checkpoint,
    "state/*": msgs.Checkpoint,
    "events": msgs.Event,
    "power/state": msgs.PowerState,
}


@pytest.mark.parametrize(("suffix", "cls"), EXAMPLES.items())
def test_message_type_for(suffix: str, cls: type) -> None:
    assert msgs.message_type_for(suffix) is cls


def test_every_key_resolves() -> None:
    assert set(EXAMPLES) >= set(msgs.KEYS)
    for pattern, cls in msgs.KEYS.items():
        assert msgs.message_type_for(pattern) is cls
        assert msgs.message_type_for(pattern.replace("*", "someone")) is cls


@pytest.mark.parametrize("suffix", ["", "ack", "ack/a/b", "health", "usv", "usv/state/x", "nope"])
def test_unknown_keys_resolve_to_none(suffix: str) -> None:
    assert msgs.message_type_for(suffix) is None


def test_descriptor_set_is_self_contained() -> None:
    fds = descriptor_pb2.FileDescriptorSet.FromString(msgs.file_descriptor_set())
    assert [f.name for f in fds.file][-1] == "tethertwin.proto"
    # What an MCAP reader does: build a fresh pool from the set alone, then decode.
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    for name in msgs.tethertwin_pb2.DESCRIPTOR.message_types_by_name:
        assert pool.FindMessageTypeByName(f"tethertwin.v1.{name}") is not None
    for cls in set(msgs.KEYS.values()):
        dynamic = message_factory.GetMessageClass(
            pool.FindMessageTypeByName(cls.DESCRIPTOR.full_name)
        )
        original = cls(header=msgs.Header(seq=3, tick=2, sim_time_s=0.2, source="t"))
        decoded = dynamic.FromString(original.SerializeToString())
        assert decoded.header.source == "t" and decoded.header.seq == 3


def test_the_kit_states_the_twins_topology() -> None:
    """The provider kit (kit/) carries its own copy of the key tables: they must say what the
    twin's services do (a device built on a stale table misses an input)."""
    import tethertwin_msgs as kit  # kit/src is on pytest's path (pyproject.toml)

    from twin.services import disturbance, planner, uav, winch

    assert set(kit.KEYS) == set(msgs.KEYS)
    assert {k: set(v) for k, v in kit.PROVIDES.items()} == {
        k: set(v) for k, v in topology.PROVIDES.items() if k in kit.PROVIDES
    }
    for module, cls in (
        (disturbance, "Disturbance"),
        (winch, "Winch"),
        (uav, "Uav"),
        (planner, "Planner"),
    ):
        service = getattr(module, cls)
        assert set(kit.READS[service.name]) == set(service.inputs), service.name
