"""`Reward.score`: bit-equal to `derlc eval`, in place, GIL released, and
every bad input named by column and row."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

import derl

Batch = tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]], NDArray[np.int64]]


def random_batch(reward: derl.Reward, rows: int, seed: int) -> Batch:
    """In-range values for every column, ragged lengths up to the horizon, and
    some rows at the bounds (where ranges are easiest to get wrong)."""
    rng = np.random.default_rng(seed)
    bounds = reward.bounds
    lengths = rng.integers(0, (reward.horizon or 20) + 1, size=rows)
    steps = int(lengths.sum())

    def column(name: str, n: int) -> NDArray[np.float64]:
        lo, hi = bounds[name]
        x = rng.uniform(lo, hi, size=n)
        x[: n // 10] = lo
        x[n // 10 : n // 5] = hi
        return x

    prims = {p: column(p, rows) for p in reward.primitives}
    sigs = {s: column(s, steps) for s in reward.signals}
    return prims, sigs, lengths


def derlc_eval(derlc: Path, file: Path, batch: Batch, tmp: Path, *flags: str) -> list[float]:
    prims, sigs, lengths = batch
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    lines = []
    for i in range(len(lengths)):
        obj: dict[str, object] = {p: float(v[i]) for p, v in prims.items()}
        for s, v in sigs.items():
            obj[s] = [float(x) for x in v[offsets[i] : offsets[i + 1]]]
        lines.append(json.dumps(obj))
    data = tmp / "data.jsonl"
    data.write_text("\n".join(lines) + "\n")
    out = subprocess.run(
        [str(derlc), "eval", *flags, "--input", str(data), str(file)],
        capture_output=True,
        text=True,
        check=True,
    )
    return [json.loads(line)["reward"] for line in out.stdout.splitlines()]


def examples(root: Path) -> list[tuple[Path, str | None]]:
    household = sorted((root / "examples" / "household").glob("*.drl"))
    math = sorted((root / "examples" / "paper_math").glob("*.drl"))
    files: list[tuple[Path, str | None]] = [(f, None) for f in household]
    files += [(f, "paper_math") for f in math]
    files.append((root / "examples" / "language" / "tour.drl", None))
    return files


def test_scores_are_bit_equal_to_derlc_eval(root: Path, derlc: Path, tmp_path: Path) -> None:
    compared = 0
    for file, domain in examples(root):
        reward = derl.compile(file.read_text(), domain=domain, name=str(file))
        batch = random_batch(reward, 300, seed=len(str(file)))
        flags = ["--domain", domain] if domain else []
        expected = np.array(derlc_eval(derlc, file, batch, tmp_path, *flags))
        got = reward.score(*batch)
        assert got.dtype == np.float64 and got.shape == (300,)
        assert got.tobytes() == expected.tobytes(), file
        compared += 1
    assert compared >= 9


def test_a_2d_array_in_either_order_scores_like_the_dict(root: Path) -> None:
    file = root / "examples" / "household" / "progress.drl"
    reward = derl.compile(file.read_text())
    prims, sigs, lengths = random_batch(reward, 200, seed=7)
    expected = reward.score(prims, sigs, lengths)
    p2 = np.stack([prims[p] for p in reward.primitives], axis=1)
    s2 = np.stack([sigs[s] for s in reward.signals], axis=1)
    for order in ("C", "F"):
        got = reward.score(np.asarray(p2, order=order), np.asarray(s2, order=order), lengths)
        assert got.tobytes() == expected.tobytes()
    strided = {p: np.repeat(v, 2)[::2] for p, v in prims.items()}
    assert reward.score(strided, sigs, lengths.astype(np.int32)).tobytes() == expected.tobytes()
    assert reward.score(prims, sigs, list(map(int, lengths))).tobytes() == expected.tobytes()


def test_columns_the_formula_does_not_read_may_be_left_out() -> None:
    r = derl.compile("0.5 * g1 + 0.5 * g3", domain="paper_math")
    g = np.array([1e-6, 0.5, 1.0])
    full = {"g1": g, "g2": g, "g3": g, "g4": g}
    assert r.score({"g1": g, "g3": g}).tobytes() == r.score(full).tobytes()
    assert derl.compile("0.5", domain="paper_math").score(lengths=np.zeros(4, np.int64)).shape == (
        4,
    )
    assert r.score({"g1": g[:0], "g3": g[:0]}).shape == (0,)


def test_out_is_written_and_returned() -> None:
    r = derl.compile("0.5 * g1 + 0.5 * g3", domain="paper_math")
    g = {"g1": np.array([1e-6, 0.5, 1.0]), "g3": np.array([0.5, 0.5, 0.5])}
    out = np.full(3, np.nan)
    assert r.score(g, out=out) is out
    assert out.tobytes() == r.score(g).tobytes()
    for bad, match in [
        (np.zeros(2), "one per row"),
        (np.zeros(6)[::2], "contiguous"),
        (np.zeros(3, np.float32), "dtype is float32"),
        ([0.0, 0.0, 0.0], "found list"),
    ]:
        with pytest.raises(derl.InputError, match=match) as e:
            r.score(g, out=bad)  # type: ignore[arg-type]
        assert e.value.column == "out"
    frozen = np.zeros(3)
    frozen.flags.writeable = False
    with pytest.raises(derl.InputError, match="out: the array is read-only"):
        r.score(g, out=frozen)
    with pytest.raises(derl.InputError, match="is it also one of the inputs"):
        r.score(g, out=g["g1"])


def test_out_errors_say_what_was_passed() -> None:
    r = derl.compile("0.5 * g1 + 0.5 * g3", domain="paper_math")
    g = {"g1": np.full(3, 0.5), "g3": np.full(3, 0.5)}
    for bad, match in [
        (np.zeros(2), r"of 3 values \(one per row\), found shape \[2\]"),
        (np.zeros((3, 1)), r"1-D array of 3 values .* found shape \[3, 1\]"),
        (np.zeros(6)[::2], r"contiguous array, found strides \[16\]"),
        (np.zeros(3, np.int64), "dtype is int64; expected float64"),
        ([0.0, 0.0, 0.0], r"found list \[0\.0, 0\.0, 0\.0\]"),
    ]:
        with pytest.raises(derl.InputError, match=match) as e:
            r.score(g, out=bad)  # type: ignore[arg-type]
        assert e.value.column == "out"


def household() -> derl.Reward:
    return derl.compile("use household;\nreward success + mean(subgoal, late);")


def expect_input_error(match: str, column: str | None, row: int | None, *args: object) -> None:
    reward = household()
    with pytest.raises(derl.InputError, match=match) as e:
        reward.score(*args)  # type: ignore[arg-type]
    assert (e.value.column, e.value.row) == (column, row), str(e.value)


def test_the_signal_with_the_wrong_step_count_is_blamed() -> None:
    reward = derl.compile("use household;\nreward mean(subgoal, all) * mean(moved, all);")
    prims = {"success": np.array([1.0, 0.0])}
    lengths = np.array([3, 1])
    right, short = np.full(4, 0.5), np.full(3, 0.5)
    # Whichever comes first in the dict, the one that disagrees with lengths.
    for sigs, wrong in [
        ({"subgoal": right, "moved": short}, "moved"),
        ({"subgoal": short, "moved": right}, "subgoal"),
    ]:
        with pytest.raises(
            derl.InputError, match=f"signal `{wrong}` has 3 steps; lengths add up to 4"
        ) as e:
            reward.score(prims, sigs, lengths)
        assert e.value.column == wrong
    with pytest.raises(derl.InputError, match="signals: the 2-D array has 3 rows") as e:
        reward.score(prims, np.full((3, 4), 0.5, order="F"), lengths)
    assert e.value.column == "signals"


def test_bad_input_raises_naming_column_and_row() -> None:
    ok = np.array([0.0, 1.0, 0.5])
    lengths = np.array([2, 0, 1])
    sig = np.array([0.5, 0.5, 0.5])
    prims = {"success": ok}
    sigs = {"subgoal": sig}
    expect_input_error(
        r"primitive `success`, row 1: 1\.5 is outside",
        "success",
        1,
        {"success": np.array([0.0, 1.5, 0.0])},
        sigs,
        lengths,
    )
    expect_input_error(
        "signal `subgoal`, row 2: NaN is not a finite",
        "subgoal",
        2,
        prims,
        {"subgoal": np.array([0.5, 0.5, np.nan])},
        lengths,
    )
    expect_input_error(
        "signal `subgoal`, row 0: -1 is outside",
        "subgoal",
        0,
        prims,
        {"subgoal": np.array([0.5, -1.0, 0.5])},
        lengths,
    )
    expect_input_error(
        "dtype is int64; expected float64",
        "success",
        None,
        {"success": np.array([0, 1, 0])},
        sigs,
        lengths,
    )
    expect_input_error(
        r"expected a 1-D array .* shape \[3, 1\]",
        "success",
        None,
        {"success": ok[:, None]},
        sigs,
        lengths,
    )
    expect_input_error("found list", "success", None, {"success": [0.0, 1.0, 0.5]}, sigs, lengths)
    expect_input_error("did you mean `success`", "sucess", None, {"sucess": ok}, sigs, lengths)
    expect_input_error(
        "is a signal of this domain: pass it in signals=",
        "subgoal",
        None,
        {"success": ok, "subgoal": ok},
        sigs,
        lengths,
    )
    expect_input_error(
        "`subgoal` is missing: the formula reads it", "subgoal", None, prims, {}, lengths
    )
    expect_input_error(
        "has 2 rows; the other primitives have 3",
        "steps_used",
        None,
        {"success": ok, "steps_used": ok[:2]},
        sigs,
        lengths,
    )
    expect_input_error(
        "lengths has 2 entries; the primitives have 3 rows",
        "lengths",
        None,
        prims,
        sigs,
        lengths[:2],
    )
    expect_input_error(
        "has 3 steps; lengths add up to 4", "subgoal", None, prims, sigs, np.array([2, 1, 1])
    )
    expect_input_error(
        r"lengths, row 1: -1 is not a step count", "lengths", 1, prims, sigs, np.array([2, -1, 2])
    )
    expect_input_error(
        r"lengths: .* found list with float 1\.5 at index 1",
        "lengths",
        None,
        prims,
        sigs,
        [2, 1.5, 1],
    )
    expect_input_error(r"lengths: .* found int 3", "lengths", None, prims, sigs, 3)
    expect_input_error(
        r"lengths: expected a 1-D array .* found shape \[3, 1\]",
        "lengths",
        None,
        prims,
        sigs,
        lengths[:, None],
    )
    expect_input_error("signals need lengths=", "lengths", None, prims, sigs)
    expect_input_error(
        "lengths: dtype is float64; expected integers",
        "lengths",
        None,
        prims,
        sigs,
        lengths.astype(float),
    )
    expect_input_error(
        "lengths, row 0: 51 steps; the domain's horizon is 50",
        "lengths",
        0,
        {"success": ok[:1]},
        {"subgoal": np.zeros(51)},
        np.array([51]),
    )
    expect_input_error(
        r"needs one column per primitive .*success, steps_used: 2.*found 3",
        None,
        None,
        np.zeros((3, 3)),
        sigs,
        lengths,
    )
    expect_input_error("expected a dict .* found str", None, None, "success", sigs, lengths)
    expect_input_error("keys must be column names", None, None, {1: ok}, sigs, lengths)
    with pytest.raises(derl.InputError, match="cannot tell how many rows"):
        derl.compile("0.5", domain="paper_math").score({})


@pytest.mark.parametrize(
    "make",
    [
        '{g: np.full(rows, 0.5) for g in ("g1", "g2", "g3", "g4")}',
        'np.full((rows, 4), 0.5, order="F")',
    ],
)
def test_the_inputs_are_read_in_place(tmp_path: Path, make: str) -> None:
    """Peak memory grows by the output only, not by a copy of the inputs (in a
    child process, so that no earlier peak hides the growth)."""
    code = f"""
import resource, numpy as np, derl
rows = 2_000_000
r = derl.compile("0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4", domain="paper_math")
x = {make}
r.score({{g: np.full(10, 0.5) for g in ("g1", "g2", "g3", "g4")}})
peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
before = peak()
out = r.score(x)
assert out.shape == (rows,)
print(before, peak())
"""
    run = [sys.executable, "-c", code]
    out = subprocess.run(run, capture_output=True, text=True, check=True, cwd=tmp_path)
    before, after = map(int, out.stdout.split())
    output = 2_000_000 * 8
    copy = 4 * output
    assert after - before < output + copy // 2, (before, after)


def test_the_gil_is_released_while_scoring() -> None:
    """With a switch interval of 100 s, another thread only runs while this one
    releases the GIL of its own accord: if it ran during `score`, the scorer
    released it. (A first call beforehand does the one-time imports, which may
    release the GIL themselves.)"""
    r = derl.compile("0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4", domain="paper_math")
    cols = {g: np.full(4_000_000, 0.5) for g in ("g1", "g2", "g3", "g4")}
    r.score({g: c[:10] for g, c in cols.items()})
    count = [0]
    started, go = threading.Event(), threading.Event()

    def spin() -> None:
        started.set()
        go.wait()
        for _ in range(200_000):
            count[0] += 1

    old = sys.getswitchinterval()
    sys.setswitchinterval(100.0)
    try:
        t = threading.Thread(target=spin)
        t.start()
        started.wait()
        # `spin` is now blocked in `go.wait()`; once woken it needs the GIL,
        # which this thread gives up only inside `score`, if `score` does.
        go.set()
        before = count[0]
        # On a loaded machine `spin` may not be scheduled within one call.
        for _ in range(50):
            r.score(cols)
            if count[0] > before:
                break
        during = count[0] - before
        t.join()
    finally:
        sys.setswitchinterval(old)
    assert during > 0, "no other thread ran while the JIT scored"
