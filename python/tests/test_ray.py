"""The Ray executor (`outer.executor = "ray"`) on a head node this test
starts: loopback only, token authentication on. quick.toml, shrunk to a tiny
budget, ends exactly as under the local executor on the same seed; so does
an external trainer. The task body (`derl.ray_driver.run_task`) is tested
without a cluster too."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from runs import EXTERNAL, HOUSEHOLD, TINY, derl_run, events, merge, outcome, shrunk

from derl.ray_driver import run_task

ray = pytest.importorskip("ray")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def ray_env(token: str | None) -> dict[str, str]:
    """This environment with token authentication on (`token`) or not
    (`None`), Ray's usage reporting off, and Ray's single-machine mode on:
    without it Ray replaces `--node-ip-address=127.0.0.1` by the machine's
    interface (`resolve_ip_for_localhost`); with it every address is loopback
    and no other node can join."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")}
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    env["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    if token is not None:
        env["RAY_AUTH_MODE"] = "token"
        env["RAY_AUTH_TOKEN"] = token
    return env


class Cluster:
    """A head node of its own: its address and the environment that reaches it."""

    def __init__(self, address: str, env: dict[str, str]) -> None:
        self.address = address
        self.env = env


@pytest.fixture(scope="module")
def cluster() -> Iterator[Cluster]:
    """`ray start --head --block` on 127.0.0.1 with a fresh token, stopped
    (its whole process group) however the tests end."""
    ray_bin = Path(sys.executable).parent / "ray"
    token = secrets.token_hex(32)
    env = ray_env(token)
    port = free_port()
    # Short: Ray's unix sockets live under it.
    temp = tempfile.mkdtemp(prefix="derl-ray-", dir="/tmp")
    head = subprocess.Popen(
        [
            str(ray_bin),
            "start",
            "--head",
            "--block",
            "--node-ip-address=127.0.0.1",
            f"--port={port}",
            "--num-cpus=2",
            "--num-gpus=0",
            "--include-dashboard=false",
            "--object-store-memory=100000000",
            "--disable-usage-stats",
            f"--temp-dir={temp}",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )

    def stop() -> None:
        if head.poll() is None:
            os.killpg(head.pid, signal.SIGTERM)
            try:
                head.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(head.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        head.wait()
        shutil.rmtree(temp, ignore_errors=True)

    try:
        address = f"127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while True:
            assert head.poll() is None, head.stderr.read().decode() if head.stderr else ""
            up = subprocess.run(
                [str(ray_bin), "status", f"--address={address}"],
                env=env,
                capture_output=True,
                timeout=60,
            )
            if up.returncode == 0:
                break
            assert time.monotonic() < deadline, up.stderr.decode()
            time.sleep(1)
        yield Cluster(address, env)
    finally:
        stop()


def test_the_cluster_is_loopback_only_and_refuses_a_driver_without_the_token(
    cluster: Cluster,
) -> None:
    probe = (
        f"import ray, json; ray.init(address={cluster.address!r}, "
        "_node_ip_address='127.0.0.1', logging_level='ERROR'); "
        "print(json.dumps([n['NodeManagerAddress'] for n in ray.nodes()]))"
    )
    ok = subprocess.run(
        [sys.executable, "-c", probe], env=cluster.env, capture_output=True, text=True, timeout=120
    )
    assert ok.returncode == 0, ok.stderr[-3000:]
    assert json.loads(ok.stdout.strip().splitlines()[-1]) == ["127.0.0.1"]
    try:
        wrong = subprocess.run(
            [sys.executable, "-c", probe],
            env=ray_env(secrets.token_hex(32)),
            capture_output=True,
            text=True,
            timeout=90,
        )
    except subprocess.TimeoutExpired:
        return  # still knocking: refused all the same
    assert wrong.returncode != 0, wrong.stdout


def on_ray(cluster: Cluster) -> dict[str, Any]:
    return {"outer": {"executor": "ray", "ray_address": cluster.address, "ray_num_cpus": 1}}


# quick.toml's inner runs at their smallest too: a few steps, validated on few
# tasks. Their length does not change what is compared (every phase's runs
# as tasks, the same outcome), and at quick.toml's 30 steps validated every 2
# steps on 64 tasks the two runs took most of the Python suite's time.
QUICK: dict[str, Any] = merge(
    TINY, {"inner": {"grpo": {"max_steps": 6}, "eval": {"validation_tasks": 16}}}
)


def test_quick_toml_on_ray_ends_as_on_the_local_executor(
    tmp_path: Path, derl_bin: Path, cluster: Cluster
) -> None:
    local = shrunk(HOUSEHOLD / "quick.toml", QUICK, tmp_path / "local.toml")
    remote = shrunk(HOUSEHOLD / "quick.toml", merge(QUICK, on_ray(cluster)), tmp_path / "ray.toml")
    derl_run(derl_bin, local, tmp_path / "local")
    derl_run(derl_bin, remote, tmp_path / "ray", env=cluster.env)
    ev = events(tmp_path / "ray")
    clusters = [e["cluster"] for e in ev if e["event"] == "cluster"]
    phases = {e["phase"] for e in ev if e["event"] == "cluster"}
    assert {"race round 1 stage 1", "final"} <= phases, phases
    assert all(c["nodes"] == ["127.0.0.1"] for c in clusters), clusters
    assert all(c["resources"]["CPU"] == 2 for c in clusters), clusters
    # Every inner run was a `derl inner-run` task.
    assert list((tmp_path / "ray" / "race").glob("e*/seed-0/inner-run.json"))
    assert outcome(tmp_path / "ray") == outcome(tmp_path / "local")


def test_an_external_trainer_on_ray_ends_as_locally(
    tmp_path: Path, derl_bin: Path, cluster: Cluster
) -> None:
    small = merge(
        TINY,
        {
            "outer": {"iterations": 1},
            "inner": {"workdir": str(EXTERNAL), "grpo": {"max_steps": 4}},
            "final": {"max_steps": 4},
        },
    )
    local = shrunk(EXTERNAL / "run.toml", small, tmp_path / "local.toml")
    remote = shrunk(EXTERNAL / "run.toml", merge(small, on_ray(cluster)), tmp_path / "ray.toml")
    derl_run(derl_bin, local, tmp_path / "local")
    derl_run(derl_bin, remote, tmp_path / "ray", env=cluster.env)
    assert outcome(tmp_path / "ray") == outcome(tmp_path / "local")


def task(tmp_path: Path, script: str, timeout_s: float = 0.0) -> dict[str, Any]:
    return {
        "argv": ["sh", "-c", script],
        "env": {"DERL_TEST": "7"},
        "cwd": str(tmp_path),
        "out": str(tmp_path / "out"),
        "files": {"in.txt": "hello"},
        "result": "score.json",
        "timeout_s": timeout_s,
    }


def test_a_task_writes_its_files_runs_and_returns_its_result(tmp_path: Path) -> None:
    o = run_task(task(tmp_path, 'cat out/in.txt > out/score.json; echo "$DERL_TEST" >&2'))
    assert o["exit_code"] == 0 and o["result"] == "hello" and o["stderr_tail"] == "7\n", o
    o = run_task(task(tmp_path, "echo boom >&2; exit 4"))
    assert (o["exit_code"], o["result"], o["stderr_tail"]) == (4, None, "boom\n")


def test_a_task_past_its_timeout_is_killed_with_its_children(tmp_path: Path) -> None:
    o = run_task(
        task(tmp_path, "sh -c 'trap \"\" TERM; sleep 60' & echo $! > child; sleep 60", 0.5)
    )
    assert o["timed_out"], o
    stat = Path(f"/proc/{int((tmp_path / 'child').read_text())}/stat")

    def running() -> bool:
        # Gone, or a zombie waiting for init to reap it: not running either way.
        try:
            return ") Z" not in stat.read_text()
        except FileNotFoundError:
            return False

    # SIGKILL is delivered asynchronously: give a loaded machine a moment.
    for _ in range(100):
        if not running():
            break
        time.sleep(0.1)
    assert not running(), stat.read_text()
