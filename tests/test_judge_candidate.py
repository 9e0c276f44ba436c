"""experiments/gpu/judge_candidate.sh runs the commands it says, with a stand-in for Python (no physics)."""

import os
import stat
import subprocess

SCRIPT = os.path.join(os.path.dirname(__file__), "..", "experiments", "gpu", "judge_candidate.sh")


def _fake_python(tmp_path):
    log = tmp_path / "calls.log"
    fake = tmp_path / "fakepy"
    # Each call is logged; evaluate-like calls print a line the script's grep / tail keep.
    fake.write_text(f'#!/bin/sh\necho "$@" >> {log}\necho "full stand-in, 1 starts"\n')
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    return fake, log


def _run(tmp_path, env_extra):
    fake, log = _fake_python(tmp_path)
    env = dict(os.environ, PY=str(fake), **env_extra)
    work = tmp_path / "work"
    work.mkdir()
    r = subprocess.run(["bash", SCRIPT, "cand.msgpack", str(tmp_path / "out"), "3"], cwd=work, env=env,
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return log.read_text().splitlines()


def test_judge_runs_tracking_capture_and_shoves(tmp_path):
    calls = _run(tmp_path, {})
    tracking = [c for c in calls if c.startswith("-m mjxmocap.physics.evaluate")]
    assert len(tracking) == 4  # speeds 1, 0.8, 1.25 and the shoves
    assert any("--push" in c for c in tracking)
    points = [c for c in calls if c.startswith("-m experiments.failure_points")]
    assert len(points) == 1 and "--policy cand.msgpack" in points[0] and "/out/failure_points.json" in points[0]
    captures = [c for c in calls if c.startswith("-m mjxmocap.evaluate")]
    assert len(captures) == 1 and "--seed 3" in captures[0] and "--policy cand.msgpack" in captures[0]


def test_skip_tracking_leaves_only_the_capture_side(tmp_path):
    calls = _run(tmp_path, {"SKIP_TRACKING": "1"})
    assert not [c for c in calls if "mjxmocap.physics.evaluate" in c or "failure_points" in c]
    assert len([c for c in calls if c.startswith("-m mjxmocap.evaluate")]) == 1
