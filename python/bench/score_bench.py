"""Benchmark: scoring 10^6 rows from numpy through ``Reward.score`` against
the same scoring from Rust (``derlc bench``'s validated JIT figure: the same
``Scorer::score`` call on a prepared batch), and the paper formula against the
plain numpy expression of it, measured in one run.

Usage: ``python bench/score_bench.py [--derlc PATH] [--rows N] [--rounds R]``
(``make bench-python``). Prints a table and exits 1 when a ratio to Rust
exceeds its target (1.5) or ``Reward.score`` is less than 2x the speed of the
numpy expression (issue 25), whose results it must equal bit for bit; the
figures are quoted in docs/python.md and docs/performance.md.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import derl

ROOT = Path(__file__).resolve().parents[2]
TARGET = 1.5
NUMPY_TARGET = 2.0


def rust_ns_per_row(derlc: Path, file: Path, rows: int, steps: int, domain: str | None) -> float:
    args = [str(derlc), "bench", "--format", "json", "--batch", str(rows), "--steps", str(steps)]
    if domain:
        args += ["--domain", domain]
    out = subprocess.run([*args, str(file)], capture_output=True, text=True, check=True)
    report: dict[str, Any] = json.loads(out.stdout.splitlines()[-1])
    return float(report["jit_validated_ns_per_traj"])


def python_ns_per_row(reward: derl.Reward, rows: int, steps: int, out: bool) -> float:
    """Median over repeated calls, after one warm-up call, like derlc bench."""
    rng = np.random.default_rng(0)
    bounds = reward.bounds
    lengths = rng.integers(0, steps + 1, size=rows) if reward.signals else None
    total = int(lengths.sum()) if lengths is not None else 0
    prims = {p: rng.uniform(*bounds[p], size=rows) for p in reward.primitives}
    sigs = {s: rng.uniform(*bounds[s], size=total) for s in reward.signals} or None
    buf = np.empty(rows) if out else None
    reward.score(prims, sigs, lengths, out=buf)
    times: list[float] = []
    deadline = time.perf_counter() + 1.0
    while len(times) < 5 or time.perf_counter() < deadline:
        t = time.perf_counter()
        reward.score(prims, sigs, lengths, out=buf)
        times.append(time.perf_counter() - t)
    return statistics.median(times) / rows * 1e9


def median_s(f: Callable[[], object]) -> float:
    """Median seconds of ``f()`` over at least 5 calls and 1 s, after a warm-up."""
    f()
    times: list[float] = []
    deadline = time.perf_counter() + 1.0
    while len(times) < 5 or time.perf_counter() < deadline:
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def against_numpy(rows: int, rounds: int) -> float:
    """``Reward.score`` on the paper formula against the numpy expression of
    it (same operation order, so the same bits), interleaved rounds; returns
    numpy's time over derl's."""
    file = ROOT / "examples/paper_math/weighted.drl"
    reward = derl.compile(file.read_text(), domain="paper_math", name=str(file))
    rng = np.random.default_rng(1)
    g = {p: rng.uniform(*reward.bounds[p], size=rows) for p in reward.primitives}

    def expression() -> np.ndarray:
        return 0.4 * g["g1"] + 0.3 * g["g2"] + 0.2 * g["g3"] + 0.1 * g["g4"]

    got, want = reward.score(g), expression()
    if not np.array_equal(got.view(np.uint64), want.view(np.uint64)):
        raise SystemExit("Reward.score and the numpy expression differ")
    ours: list[float] = []
    theirs: list[float] = []
    for _ in range(rounds):
        ours.append(median_s(lambda: reward.score(g)))
        theirs.append(median_s(expression))
    d, n = statistics.median(ours), statistics.median(theirs)
    print(
        f"paper formula vs numpy: Reward.score {d / rows * 1e9:.2f} ns per row, "
        f"numpy expression {n / rows * 1e9:.2f} ns per row (bit-equal): "
        f"{n / d:.2f}x numpy (target >= {NUMPY_TARGET})"
    )
    return n / d


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--derlc", type=Path, default=ROOT / "target" / "release" / "derlc")
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    cases = [
        (ROOT / "examples/paper_math/weighted.drl", "paper_math", 0),
        (ROOT / "examples/household/progress.drl", None, 8),
    ]
    print(f"{args.rows} rows, median of {args.rounds} interleaved rounds (ns per row)")
    print(f"{'formula':<14} {'rust':>8} {'python':>8} {'ratio':>6} {'py out=':>8} {'ratio':>6}")
    worst = 0.0
    for file, domain, steps in cases:
        reward = derl.compile(file.read_text(), domain=domain, name=str(file))
        rust: list[float] = []
        fresh: list[float] = []
        reused: list[float] = []
        for _ in range(args.rounds):  # interleaved, so load changes hit both
            rust.append(rust_ns_per_row(args.derlc, file, args.rows, steps, domain))
            fresh.append(python_ns_per_row(reward, args.rows, steps, out=False))
            reused.append(python_ns_per_row(reward, args.rows, steps, out=True))
        r, f, o = (statistics.median(x) for x in (rust, fresh, reused))
        worst = max(worst, f / r, o / r)
        print(f"{file.stem:<14} {r:>8.2f} {f:>8.2f} {f / r:>6.2f} {o:>8.2f} {o / r:>6.2f}")
    print(f"worst ratio {worst:.2f} (target <= {TARGET})")
    speedup = against_numpy(args.rows, args.rounds)
    return 0 if worst <= TARGET and speedup >= NUMPY_TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
