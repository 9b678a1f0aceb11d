"""Helpers of the `derl run` tests: tiny configs, running the binary, and
what a finished run directory says."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import tomllib

ROOT = Path(__file__).resolve().parents[2]
HOUSEHOLD = ROOT / "examples" / "household"
EXTERNAL = ROOT / "examples" / "external"


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """`base` with `over`'s keys replaced, tables merged key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def to_toml(table: dict[str, Any], prefix: str = "") -> str:
    """The TOML of a table of scalars, lists of scalars and sub-tables."""
    plain = {k: v for k, v in table.items() if not isinstance(v, dict)}
    lines = [f"{k} = {json.dumps(v)}" for k, v in plain.items()]
    text = (f"[{prefix}]\n" if prefix and plain else "") + "".join(f"{line}\n" for line in lines)
    for k, v in table.items():
        if isinstance(v, dict):
            text += to_toml(v, f"{prefix}.{k}" if prefix else k)
    return text


def shrunk(config: Path, over: dict[str, Any], out: Path) -> Path:
    """`config` with `over` applied, written to `out`; its relative baselines
    and GiGPO formula made absolute (the copy lives elsewhere)."""
    table = tomllib.loads(config.read_text())
    base = config.parent
    final = table.get("final", {})
    if "baselines" in final:
        final["baselines"] = [str((base / b).resolve()) for b in final["baselines"]]
    if "gigpo" in final:
        final["gigpo"] = str((base / final["gigpo"]).resolve())
    outer = table.setdefault("outer", {})
    outer["references"] = [
        str((base / r).resolve()) for r in outer.get("references", ["outcome.drl"])
    ]
    out.write_text(to_toml(merge(table, over)))
    return out


# The search and final protocol at their smallest: what the tests compare.
TINY: dict[str, Any] = {
    "meta": {"sft_samples": 200, "sft_steps": 30, "budget": 24},
    "outer": {
        "iterations": 2,
        "candidates": 3,
        "workers": 2,
        "inner_time_limit_s": 0,
        "eval_every": 2,
    },
    "race": {"stages": [1, 2], "calibrate": 0, "last_stage": "search"},
    "final": {"seeds": 1, "max_steps": 4, "test_tasks": 16},
}


def derl_run(
    derl_bin: Path, config: Path, out: Path, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    """`derl run CONFIG --out OUT --json`; fails the test with stderr if it fails."""
    p = subprocess.run(
        [str(derl_bin), "run", str(config), "--out", str(out), "--json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert p.returncode == 0, p.stderr[-4000:]
    return p


def events(run: Path) -> list[dict[str, Any]]:
    """`events.jsonl` of a run directory."""
    lines = (run / "events.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def outcome(run: Path) -> dict[str, Any]:
    """What a run found, without its timings: every candidate's formula, fate
    and inner scores, the race, and the final table."""
    results = json.loads((run / "results.json").read_text())
    board = json.loads((run / "leaderboard.json").read_text())
    rows = [
        {
            "name": r["name"],
            "formula": r["formula"],
            "runs": [
                (x["status"], x["score"], x["curve"], x["validation"], x["tests"])
                for x in r["runs"]
            ],
        }
        for r in results["rows"]
    ]
    race = json.loads((run / "race.json").read_text())
    return {
        "leaderboard": [(b["formula"], b["scores"], b["status"]) for b in board],
        "race": [[(e["label"], e["scores"]) for e in r["entries"]] for r in race["races"]],
        "winner": race["pick"]["entry"],
        "rows": rows,
    }
