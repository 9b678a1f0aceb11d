"""External inner trainers (`[inner] command`): `derl run` hands every
candidate to examples/external/toy_trainer.py and scores what it reports;
failures score 0 with the trainer's stderr and the run goes on; a killed run
resumes and ends as an uninterrupted one."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from runs import EXTERNAL, TINY, derl_run, events, merge, outcome, shrunk

# The trainer's budget at its smallest; the trainer runs where it ships.
SMALL: dict[str, Any] = merge(
    TINY,
    {
        "inner": {"workdir": str(EXTERNAL), "grpo": {"max_steps": 6}},
        "final": {"max_steps": 8},
    },
)


def auc(curve: list[list[float]]) -> float:
    """The outer score `auc` of a curve, as `exec::auc` computes it."""
    end = curve[-1][0]
    area, prev = 0.0, 0.0
    for step, v in curve:
        area += v * max(step - prev, 0)
        prev = max(prev, step)
    return area / end


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory, derl_bin: Path) -> Path:
    """One uninterrupted run of the example under the small budget."""
    d = tmp_path_factory.mktemp("external")
    cfg = shrunk(EXTERNAL / "run.toml", SMALL, d / "run.toml")
    derl_run(derl_bin, cfg, d / "run")
    return d / "run"


def test_every_inner_run_is_the_trainers_and_scored_from_its_result(reference: Path) -> None:
    ev = events(reference)
    inner = [e for e in ev if e["event"] == "inner"]
    # The race's stages (proposals, the reference, the incumbent) and the
    # final protocol all go through the external trainer.
    phases = {e["phase"] for e in inner}
    assert "final" in phases and "race round 1 stage 1" in phases, phases
    assert all(p == "final" or p.startswith("race round ") for p in phases), phases
    assert all(e["status"] == "ok" for e in inner), inner
    # Every search run: the formula handed over, the trainer's own files,
    # and the score read off its score.json as the built-in runs' are.
    board = json.loads((reference / "leaderboard.json").read_text())
    assert board
    race = json.loads((reference / "race.json").read_text())
    runs = sorted((reference / "race").glob("e*/seed-*"))
    assert len(runs) == sum(len(e["scores"]) for e in race["races"][0]["entries"])
    for d in runs:
        formula = (d / "reward.drl").read_text()
        assert "use household;" in formula
        assert "max_steps = 6" in (d / "inner.toml").read_text()
        assert (d / "policy" / "policy.json").exists() and (d / "stderr.log").exists()
        reported = json.loads((d / "score.json").read_text())
        record = json.loads((d / "result.json").read_text())
        curve = reported["curve"] + [[reported["steps"], reported["validation"]]]
        assert record["curve"] == curve
        assert record["score"] == pytest.approx(auc(curve), abs=1e-12)
        assert record["last"] == reported["metrics"]
    # The final table holds the trainer's test splits.
    results = json.loads((reference / "results.json").read_text())
    for row in results["rows"]:
        d = reference / "final" / row["name"] / f"seed-{row['seeds'][0]}"
        tests = json.loads((d / "score.json").read_text())["tests"]
        assert [row["splits"][s]["values"][0] for s in ("L0", "L1", "L2")] == [
            tests["L0"],
            tests["L1"],
            tests["L2"],
        ]


# A trainer that fails in a different way on each of its first four calls,
# then trains: `derl run` must score those 0 and go on.
# Fails every other call, four ways; trains otherwise. A phase where every
# inner run failed would stop the run, so the failures alternate with runs
# that train.
FLAKY = """
import os, pathlib, sys, time
counter = pathlib.Path(sys.argv[1])
n = int(counter.read_text()) if counter.exists() else 0
counter.write_text(str(n + 1))
if n == 0:
    sys.stderr.write("Traceback: CUDA out of memory\\n")
    sys.exit(3)
if n == 2:
    print("trained, but forgot the result", file=sys.stderr)
    sys.exit(0)
if n == 4:
    pathlib.Path(os.environ["DERL_RESULT"]).write_text('{"validation": "high"}')
    sys.exit(0)
if n == 6:
    print("thinking", file=sys.stderr, flush=True)
    time.sleep(600)
os.execvp(sys.executable, [sys.executable, "toy_trainer.py"])
"""


def test_failures_score_zero_with_the_stderr_tail_and_the_run_goes_on(
    tmp_path: Path, derl_bin: Path
) -> None:
    flaky = tmp_path / "flaky.py"
    flaky.write_text(FLAKY)
    over = {
        "outer": {"workers": 1, "inner_time_limit_s": 5},
        "inner": {"command": [sys.executable, str(flaky), str(tmp_path / "calls")]},
    }
    cfg = shrunk(EXTERNAL / "run.toml", merge(SMALL, over), tmp_path / "run.toml")
    p = derl_run(derl_bin, cfg, tmp_path / "run")
    inner = [e for e in events(tmp_path / "run") if e["event"] == "inner"]
    failed = [e for e in inner if e["status"] != "ok"]
    assert [e["status"] for e in failed] == ["failed", "failed", "failed", "timed_out"], inner
    assert all(e["score"] == 0 for e in failed)
    reasons = [e["reason"] for e in failed]
    assert "exited with status 3" in reasons[0] and "CUDA out of memory" in reasons[0]
    assert "wrote no score.json" in reasons[1] and "forgot the result" in reasons[1]
    assert "not a trainer result" in reasons[2] and "invalid type" in reasons[2]
    assert "wall-time limit of 5.0 s" in reasons[3] and "thinking" in reasons[3]
    # The run went on: later runs trained, and the final table exists; it
    # says how many failed, on stderr and in results.md.
    assert any(e["status"] == "ok" for e in inner[4:])
    assert (tmp_path / "run" / "results.json").exists()
    assert "4 of " in p.stderr and "(failed: 3, timed_out: 1)" in p.stderr, p.stderr
    assert "**Failed inner runs:** 4 of " in (tmp_path / "run" / "results.md").read_text()


# Hangs on its third call (after telling the test so), trains otherwise.
GATE = """
import os, pathlib, sys, time
state = pathlib.Path(sys.argv[1])
counter = state / "calls"
n = int(counter.read_text()) if counter.exists() else 0
counter.write_text(str(n + 1))
if n == 2 and not (state / "resumed").exists():
    (state / "hung.pid").write_text(str(os.getpid()))
    time.sleep(600)
os.execvp(sys.executable, [sys.executable, "toy_trainer.py"])
"""


def test_a_killed_run_resumes_like_an_uninterrupted_one(
    tmp_path: Path, derl_bin: Path, reference: Path
) -> None:
    gate = tmp_path / "gate.py"
    gate.write_text(GATE)
    over = {
        "outer": {"workers": 1},
        "inner": {"command": [sys.executable, str(gate), str(tmp_path)]},
    }
    cfg = shrunk(EXTERNAL / "run.toml", merge(SMALL, over), tmp_path / "run.toml")
    run = tmp_path / "run"
    p = subprocess.Popen(
        [str(derl_bin), "run", str(cfg), "--out", str(run), "--quiet"], start_new_session=True
    )
    try:
        deadline = time.monotonic() + 600
        while not (tmp_path / "hung.pid").exists():
            assert p.poll() is None, "derl run ended before the trainer hung"
            assert time.monotonic() < deadline
            time.sleep(0.2)
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        # The hung trainer is in its own process group: end it too.
        pid = tmp_path / "hung.pid"
        if pid.exists():
            try:
                os.killpg(int(pid.read_text()), signal.SIGKILL)
            except ProcessLookupError:
                pass
    (tmp_path / "resumed").touch()
    r = subprocess.run(
        [str(derl_bin), "run", "--resume", str(run), "--json"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    # Only the run in flight at the kill trained twice: every finished one
    # was kept (by the checkpoint or as a reused inner result).
    runs_before = sum(e["event"] == "inner" for e in events(reference))
    assert int((tmp_path / "calls").read_text()) == runs_before + 1
    assert any(e["event"] == "resume" for e in events(run))
    assert outcome(run) == outcome(reference)
