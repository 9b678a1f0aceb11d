"""`derl.trl.reward_function` in a real `trl.GRPOTrainer` run: a tiny random
causal LM and a character tokenizer built here (nothing is downloaded)."""

from __future__ import annotations

import pickle
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import derl
import derl.trl

# A domain of two completion features, and the formula the trainer optimises.
DOMAIN = """
/// Share of the completion's characters that are `a`.
primitive share_a: [0, 1];
/// Length of the completion over the longest allowed.
primitive length: [0, 1];
"""
FORMULA = "0.7 * share_a + 0.3 * (1 - length)"
MAX_COMPLETION = 6


def share_a(completion: str) -> float:
    return completion.count("a") / max(len(completion), 1)


def length(completion: str) -> float:
    return min(len(completion), MAX_COMPLETION) / MAX_COMPLETION


def by_hand(completion: str) -> float:
    return 0.7 * share_a(completion) + 0.3 * (1 - length(completion))


def tiny_model_and_tokenizer() -> tuple[Any, Any]:
    import torch
    from tokenizers import Tokenizer, decoders, models
    from transformers import GPT2Config, GPT2LMHeadModel, PreTrainedTokenizerFast

    torch.manual_seed(0)
    specials = ["<pad>", "<eos>", "<unk>"]
    chars = list("abcd xyz")
    vocab = {t: i for i, t in enumerate(specials + chars)}
    # BPE without merges is a character tokenizer.
    tok = Tokenizer(models.BPE(vocab=vocab, merges=[], unk_token="<unk>"))
    tok.decoder = decoders.Fuse()
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=tok, pad_token="<pad>", eos_token="<eos>", unk_token="<unk>"
    )
    tokenizer.padding_side = "left"
    config = GPT2Config(
        vocab_size=len(vocab),
        n_positions=64,
        n_embd=16,
        n_layer=1,
        n_head=2,
        bos_token_id=vocab["<eos>"],
        eos_token_id=vocab["<eos>"],
        pad_token_id=vocab["<pad>"],
    )
    return GPT2LMHeadModel(config), tokenizer


def test_grpo_trainer_logs_the_formula_on_its_completions(tmp_path: Path) -> None:
    from datasets import Dataset
    from trl.trainer.grpo_config import GRPOConfig
    from trl.trainer.grpo_trainer import GRPOTrainer

    (tmp_path / "text.drl").write_text(DOMAIN)
    seen: list[str] = []

    def recorded_share_a(completion: str, prompt: str) -> float:
        assert prompt in {"ab", "ba", "cd", "dc"}
        seen.append(completion)
        return share_a(completion)

    reward = derl.trl.reward_function(
        FORMULA,
        primitives={"share_a": recorded_share_a, "length": length},
        domain="text",
        stdlib=tmp_path,
        name="derl_text",
    )
    assert reward.__name__ == "derl_text"
    model, tokenizer = tiny_model_and_tokenizer()
    batch, steps = 4, 3
    args = GRPOConfig(
        output_dir=str(tmp_path / "out"),
        per_device_train_batch_size=batch,
        num_generations=2,
        max_completion_length=MAX_COMPLETION,
        max_steps=steps,
        logging_steps=1,
        learning_rate=1e-3,
        report_to="none",
        use_cpu=True,
        save_strategy="no",
        seed=0,
    )
    data = Dataset.from_dict({"prompt": ["ab", "ba", "cd", "dc"] * 4})
    trainer = GRPOTrainer(
        model=model,
        reward_funcs=[reward],
        args=args,
        train_dataset=data,
        processing_class=tokenizer,
    )
    trainer.train()

    logged = [h for h in trainer.state.log_history if "rewards/derl_text/mean" in h]
    assert len(logged) == steps and len(seen) == steps * batch
    for step, entry in enumerate(logged):
        completions = seen[step * batch : (step + 1) * batch]
        expected = [by_hand(c) for c in completions]
        print(f"step {step + 1}: completions {completions!r}")
        print(
            f"  formula by hand: mean {np.mean(expected):.6f}; "
            f"logged rewards/derl_text/mean {entry['rewards/derl_text/mean']:.6f}, "
            f"reward {entry['reward']:.6f}, derl_text/share_a {entry['derl_text/share_a']:.6f}"
        )
        assert entry["rewards/derl_text/mean"] == pytest.approx(np.mean(expected), rel=1e-6)
        assert entry["reward"] == pytest.approx(np.mean(expected), rel=1e-6)
        shares = [share_a(c) for c in completions]
        assert entry["derl_text/share_a"] == pytest.approx(np.mean(shares), rel=1e-6)
    # The function itself returns exactly the formula's value per completion.
    sample = ["aaa", "", "abcd xy", "aaaaaaaa"]
    values = reward(sample, prompts=["ab"] * 4)
    assert values == [by_hand(c) for c in sample]


def test_reward_functions_check_their_callables_and_values(tmp_path: Path) -> None:
    (tmp_path / "text.drl").write_text(DOMAIN)
    kw: dict[str, Any] = {"domain": "text", "stdlib": tmp_path}
    with pytest.raises(derl.InputError, match="reads length: pass a callable"):
        derl.trl.reward_function(FORMULA, primitives={"share_a": share_a}, **kw)
    with pytest.raises(derl.InputError, match="`lenght` is not a primitive"):
        derl.trl.reward_function(
            FORMULA, {"share_a": share_a, "length": length, "lenght": len}, **kw
        )
    with pytest.raises(derl.CompileError, match="unknown-name"):
        derl.trl.reward_function("share_b", primitives={}, **kw)
    too_long = derl.trl.reward_function(FORMULA, {"share_a": share_a, "length": len}, **kw)
    with pytest.raises(derl.InputError, match=r"primitive `length`, row 1: 3 is outside") as e:
        too_long(["", "abc"])
    assert (e.value.column, e.value.row) == ("length", 1)
    clipped = derl.trl.reward_function(
        FORMULA, {"share_a": share_a, "length": len}, clip=True, **kw
    )
    assert clipped(["", "abc"]) == [0.3, 0.7 * (1 / 3) + 0.3 * (1 - 1.0)]

    def not_a_number(completion: str) -> Any:
        return "x"

    bad = derl.trl.reward_function(FORMULA, {"share_a": not_a_number, "length": length}, **kw)
    with pytest.raises(derl.InputError, match="row 0: its callable returned str 'x', not a number"):
        bad(["a"])
    # Conversational completions score their last message; dataset columns
    # reach the callables that name them.
    target = derl.trl.reward_function(
        "use text;\nreward share_a;",
        {"share_a": lambda c, answer: float(c == answer)},
        stdlib=tmp_path,
    )
    chat = [[{"role": "assistant", "content": "yes"}], [{"role": "assistant", "content": "no"}]]
    assert target(chat, prompts=["q", "q"], answer=["yes", "yes"], trainer_state=None) == [1.0, 0.0]


def test_reward_functions_pickle(tmp_path: Path) -> None:
    (tmp_path / "text.drl").write_text(DOMAIN)
    f = derl.trl.reward_function(
        FORMULA, {"share_a": share_a, "length": length}, domain="text", stdlib=tmp_path
    )
    back = pickle.loads(pickle.dumps(f))
    assert back.__name__ == "derl" and back(["aab"]) == f(["aab"])


HOUSEHOLD = "use household;\nreward 0.5 * success + 0.5 * mean(subgoal, all);"


def test_only_numbers_are_values(tmp_path: Path) -> None:
    (tmp_path / "text.drl").write_text(DOMAIN)
    for value in ["0.5", b"0.5", None, [0.5], np.array([0.5, 0.5]), {"v": 0.5}]:
        f = derl.trl.reward_function(
            "use text;\nreward share_a;", {"share_a": lambda c, v=value: v}, stdlib=tmp_path
        )
        with pytest.raises(
            derl.InputError, match=r"share_a`, row 0: its callable returned \S+ "
        ) as e:
            f(["a"])
        assert (e.value.column, e.value.row) == ("share_a", 0)
    # Python's, numpy's and 0-d numbers are numbers.
    numbers: list[Any] = [1, True, 0.25, np.float32(0.25), np.int64(1), np.array(0.25)]
    for number in numbers:
        f = derl.trl.reward_function(
            "use text;\nreward share_a;", {"share_a": lambda c, v=number: v}, stdlib=tmp_path
        )
        assert f(["a"]) == [float(number)]


def test_signal_values_are_lists_of_numbers() -> None:
    def success(completion: str) -> float:
        return 1.0

    for steps, found in [
        (["0.5", "1"], "list"),
        ("0.5", "str"),
        (0.5, r"float 0\.5 \(shape \[\]\)"),
        ([[0.5], [1.0]], r"list .* \(shape \[2, 1\]\)"),
        ([0.5, None], "list"),
        ([[0.5], 1.0], "list"),
    ]:
        f = derl.trl.reward_function(
            HOUSEHOLD, {"success": success}, signals={"subgoal": lambda c, s=steps: s}
        )
        with pytest.raises(
            derl.InputError, match=f"signal `subgoal`, row 0: its callable returned {found}"
        ) as e:
            f(["a"])
        assert (e.value.column, e.value.row) == ("subgoal", 0)
    ok = derl.trl.reward_function(
        HOUSEHOLD, {"success": success}, signals={"subgoal": lambda c: np.array([0, 1])}
    )
    assert ok(["a"]) == [0.5 + 0.5 * 0.5]


def test_what_cannot_be_called_is_refused_when_the_function_is_made(tmp_path: Path) -> None:
    (tmp_path / "text.drl").write_text(DOMAIN)
    kw: dict[str, Any] = {"domain": "text", "stdlib": tmp_path}
    with pytest.raises(
        derl.InputError, match=r"primitive `length`: expected a callable .* found float 0\.5"
    ) as e:
        derl.trl.reward_function(FORMULA, {"share_a": share_a, "length": 0.5}, **kw)  # type: ignore[dict-item]
    assert e.value.column == "length"
    with pytest.raises(
        derl.InputError, match=r"signal `subgoal`: expected a callable .* found str"
    ):
        derl.trl.reward_function(HOUSEHOLD, {"success": len}, signals={"subgoal": "steps"})  # type: ignore[dict-item]
    with pytest.raises(derl.InputError, match="primitives: expected a dict .* found list"):
        derl.trl.reward_function(FORMULA, [share_a, length], **kw)  # type: ignore[arg-type]


def test_a_column_that_cannot_be_passed_per_row_is_named(tmp_path: Path) -> None:
    (tmp_path / "text.drl").write_text(DOMAIN)
    f = derl.trl.reward_function(
        "use text;\nreward share_a;", {"share_a": lambda c, **row: share_a(c)}, stdlib=tmp_path
    )
    with pytest.warns(
        derl.trl.DroppedColumnWarning, match=r"column `answer` is dropped \(it has 1 entries for 2"
    ):
        f(["a", "b"], answer=["a"], trainer_state=None, log_metric=None)
    with pytest.warns(
        derl.trl.DroppedColumnWarning, match=r"column `level` is dropped \(it is a int"
    ):
        f(["a", "b"], level=3)
    # Once per name: the second batch does not warn again.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f(["a", "b"], answer=["a"], level=3)
        # Tuples and arrays of one entry per completion are columns.
        assert f(["a", "b"], answer=("a", "b"), score=np.array([1, 2])) == [1.0, 0.0]
