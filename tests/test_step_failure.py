"""A failed step is reported, never hidden, in one clear line (issue 22): what failed, whole,
with what to try when the model or its service can say; the traceback in the recording,
not on the console; the run's sim time the last completed tick's."""

from __future__ import annotations

from collections.abc import Mapping

import pytest
from google.protobuf.message import Message
from mcap.reader import make_reader

from tests.support.faults import TwinUnderTest, assert_outcome
from tests.support.procs import pids_matching
from twin.contract import msgs, scenario
from twin.coordinator.console import TEXT_CHARS, first_line
from twin.coordinator.inproc import LocalBus
from twin.service.runner import Service, ServiceRunner, failure

pytestmark = [pytest.mark.timeout(300), pytest.mark.usefixtures("busy_machine")]

# A station 1 m up with the dynamic plant: the UAV pulls the 1.15 m line taut (10.7 kN) and
# back-drives the drum 0.44 m in a tick, beyond what the plant's reel re-lays from: the
# winch's step 2 raises ValueError, a real failure at run time.
SHORT_DYNAMIC_LINE = ("--set", "tether.model=dynamic", "--set", "planner.height_m=1")


def _one_line(text: str) -> str:
    """The console's text with rich's wrapping undone."""
    return " ".join(text.split())


def test_a_failed_step_ends_the_run_in_one_line_at_the_last_tick_done(
    router, twin_id, tmp_path
) -> None:
    """The run ends at once, failed (its readers would wait for ever for the tick), saying
    the step and its error whole in one line; the traceback is in the recording's event; the
    summary's sim time is the tick before the failed one's; the failed service steps no
    more (one step-failed event)."""
    _, endpoint = router
    rec = tmp_path / "run.mcap"
    args = ("--duration", "5", "--record", str(rec), *SHORT_DYNAMIC_LINE)
    code, out, summary = TwinUnderTest(endpoint, twin_id, tmp_path, *args).finish()
    assert_outcome(code, out, summary, "failed")
    [event] = [ev for ev in _events(rec) if ev.kind == "step-failed"]
    line, traceback = event.text.split("\n\n", 1)
    tick = event.header.tick
    assert line.startswith(f"step {tick}: ValueError: length_m="), line
    assert traceback.startswith("Traceback (most recent call last):")
    # The reason as raised, every number whole, then what the winch says to try.
    reason, hint = line.removeprefix(f"step {tick}: ").rsplit("; ", 1)
    assert traceback.rstrip().endswith(reason)
    assert hint == 'try tether.model = "quasi-static"'  # the winch's hint for its plant
    assert summary["stopped_by"] == f"winch {line}"
    said = _one_line(out)
    assert said.count(": step-failed: ") == 1 and f"winch: step-failed: {line} (#1)" in said
    assert "Traceback" not in out and "winch: winch:" not in out
    assert summary["ticks"] == tick - 1
    assert summary["sim_time_s"] == pytest.approx((tick - 1) * 0.02)
    assert summary["recording"]["complete"], summary["recording"]
    assert not pids_matching("twin.services.", twin_id)


def test_a_model_the_scenario_cannot_build_is_one_line(router, twin_id, tmp_path) -> None:
    """A station 50 m up at r = 1.2 needs 81.7 m of line, the drum holds 80 m: the winch
    says so in one line and exits 2; no traceback."""
    _, endpoint = router
    args = ("--no-record", "--set", "planner.offset_ratio=1.2")
    code, out, summary = TwinUnderTest(endpoint, twin_id, tmp_path, *args).finish()
    assert_outcome(code, out, summary, "failed")
    said = _one_line(out)
    assert "winch: cannot start: ValueError: Winch.initial_length_m=81.7" in said
    assert "is outside the allowed range [0.5, 80.0]" in said
    assert "Traceback" not in out
    assert "winch exited during start-up" in summary["outcome"]["reasons"][0]


def _events(path) -> list[msgs.Event]:
    """The recording's events, each once (the recorder's cache query at the end may record
    one it already had: the same source and sequence number)."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        events = [msgs.Event.FromString(m.data) for _, _, m in reader.iter_messages(["events"])]
    return list({(e.service, e.header.seq): e for e in events}.values())


class _Drum(Service):
    """A winch whose model raises at its second step, its raiser saying what to try."""

    name = "winch"

    def step(
        self, tick: int, t_s: float, dt_s: float, inputs: Mapping[str, Message]
    ) -> dict[str, Message]:
        if tick == 1:
            err = ValueError("length_m=81.73800576011689 is outside [0.5, 80.0]")
            err.add_note("try winch.capacity_m = 100")
            raise err
        return {}


class _Solver(_Drum):
    """One whose service knows what to try for its models' arithmetic failures."""

    @classmethod
    def hint(cls, exc: Exception) -> str:
        return 'try tether.model = "dynamic"' if isinstance(exc, ArithmeticError) else ""


def test_what_to_try_comes_from_the_model_or_its_service() -> None:
    """A runner stepping a model that raises: the event's first line ends with the note
    its raiser attached; the traceback follows once; health carries the line alone."""
    events: list[msgs.Event] = []
    bus = LocalBus(lambda s, p: events.append(msgs.Event.FromString(p)) if s == "events" else None)
    runner = ServiceRunner(_Drum(scenario.load("calm")), bus, scenario.load("calm").run)
    assert runner.step_ready(0) and runner.step_ready(1) and runner.step_ready(2)
    [event] = events
    line, traceback = event.text.split("\n\n", 1)
    assert line == (
        "step 1: ValueError: length_m=81.73800576011689 is outside [0.5, 80.0]; "
        "try winch.capacity_m = 100"
    )
    assert "Traceback" in traceback and runner.counters.last_error == line
    assert failure(_Solver, ArithmeticError("did not\nconverge")) == (
        'ArithmeticError: did not converge; try tether.model = "dynamic"'
    )
    assert failure(_Solver, KeyError("x")) == "KeyError: 'x'"


def test_the_console_line_is_cut_at_a_word_never_in_a_number() -> None:
    numbers = " ".join(f"{i}.123456789" for i in range(100))
    line = first_line(f"{numbers}\n\nTraceback ...")
    assert len(line) <= TEXT_CHARS + 4 and line.endswith(" ...")
    assert line.removesuffix(" ...").split()[-1].endswith(".123456789")
    assert first_line("short\nmore") == "short"
