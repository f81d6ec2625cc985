"""The resolved digest (a campaign's resume key) stands across the keys added since commit
3f3f8a5 (issue 26's tether.breaking_strength_n, [tether.power], [tether.fatigue]) and the
rename of run.mode to run.clock (issue 24): results written then still resume.

The digests of that commit are written here, and computed again from its own code: its
``twin/`` is taken out of git (``git archive``, read-only) and imported in a subprocess.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.paths import ROOT
from twin.campaign import spec
from twin.contract import scenario

OLD = scenario.DIGEST_SINCE
DIGESTS_AT_OLD = {
    "calm": "e638756af06162ee",
    "sea-state-4": "9c4d75de14586d2a",
    "slow-winch": "8ca085d32db30971",
}
"""The packaged scenarios' resolved digests at 3f3f8a5 (measured there)."""
HEAVE_DESIGN_FIRST_KEYS = ["de9c881c61339276", "d05e58fe18604f17", "235ce5afdc50ae98"]
"""The first missions' keys of the packaged heave-design campaign at 3f3f8a5."""

_OLD_DIGESTS = """
import json, twin
from twin.campaign import spec
from twin.contract import scenario
print(json.dumps({
    "file": twin.__file__,
    "scenarios": {n: scenario.load(n).resolved_digest for n in NAMES},
    "heave-design": [m.key for m in spec.load("heave-design").missions()],
}))
"""


def test_the_packaged_scenarios_keep_their_digests_of_3f3f8a5() -> None:
    for name, digest in DIGESTS_AT_OLD.items():
        sc = scenario.load(name)
        assert sc.tether.breaking_strength_n is None and not sc.tether_power.enabled
        assert sc.resolved_digest == digest, name
        # The resolved file (what a launch's children load) is the same mission.
        assert scenario.loads(sc.resolved_text(), name=name).resolved_digest == digest, name
    keys = [m.key for m in spec.load("heave-design").missions()]
    assert keys[:3] == HEAVE_DESIGN_FIRST_KEYS and len(set(keys)) == len(keys) == 180


def test_a_new_key_given_a_value_or_another_clock_is_another_mission() -> None:
    base = scenario.load("sea-state-4")
    strong = base.with_overrides(["tether.breaking_strength_n=1500"])
    assert strong.resolved_digest != base.resolved_digest
    powered = base.with_overrides(["tether.power.enabled=true"])
    assert powered.resolved_digest not in (base.resolved_digest, strong.resolved_digest)
    realtime = base.with_run(clock="realtime")
    assert realtime.resolved_digest != base.resolved_digest
    assert base.with_run(clock="lockstep").resolved_digest == base.resolved_digest
    for sc in (strong, powered, realtime, scenario.load("tether-design")):
        again = scenario.loads(sc.resolved_text(), name=sc.name)
        assert again.resolved_digest == sc.resolved_digest


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_the_digests_are_those_3f3f8a5_computes(tmp_path: Path) -> None:
    known = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{OLD}^{{commit}}"])
    if known.returncode != 0:
        pytest.skip(f"commit {OLD} is not in this checkout")
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", OLD, "twin"],
        capture_output=True,
        check=True,
    )
    subprocess.run(["tar", "-x", "-C", str(tmp_path)], input=archive.stdout, check=True)
    code = _OLD_DIGESTS.replace("NAMES", repr(list(DIGESTS_AT_OLD)))
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    old = json.loads(done.stdout)
    assert Path(old["file"]).is_relative_to(tmp_path)  # its code, not this checkout's
    assert old["scenarios"] == DIGESTS_AT_OLD
    assert old["heave-design"] == [m.key for m in spec.load("heave-design").missions()]
