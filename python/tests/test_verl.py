"""`derl.verl.compute_score` as verl 0.9 runs it: loaded by verl's own
`get_custom_reward_fn` from the config keys of `examples/verl/reward.yaml`,
and called by the reward loop's naive manager, many responses at once from
its thread pool (CPU only, nothing downloaded: the "tokenizer" decodes
character codes)."""

from __future__ import annotations

import asyncio
import copy
import os
import pickle
import sys
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import derl
import derl.verl

pytest.importorskip("verl", reason="verl is pinned in requirements.txt")

import torch  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402
from verl import DataProto  # noqa: E402
from verl.experimental.reward_loop.reward_manager import get_reward_manager_cls  # noqa: E402
from verl.trainer.ppo.reward import get_custom_reward_fn, load_reward_manager  # noqa: E402

# paper_math's primitives lie in [1e-6, 1 + 1e-6]; clip=True moves 0 to 1e-6.
LO, HI = 1e-6, 1.0


def by_hand(g1: float, g2: float) -> float:
    return 0.8 * g1 + 0.2 * g2


@pytest.fixture(scope="module")
def verl_config(root: Path) -> Iterator[DictConfig]:
    """verl's own PPO trainer config (its defaults, composed by hydra), with
    the reward keys of examples/verl/reward.yaml merged in."""
    import verl
    from hydra import compose, initialize_config_dir

    config_dir = os.path.join(os.path.dirname(verl.__file__), "trainer", "config")
    with initialize_config_dir(config_dir=config_dir, version_base=None):
        config = compose("ppo_trainer")
    OmegaConf.set_struct(config, False)
    example = OmegaConf.load(root / "examples" / "verl" / "reward.yaml")
    example.reward.custom_reward_function.path = str(root / "examples" / "verl" / "derl_reward.py")
    merged = OmegaConf.merge(config, example)
    assert isinstance(merged, DictConfig)
    yield merged


def with_reward_file(config: DictConfig, path: Path, **reward_kwargs: Any) -> DictConfig:
    c = copy.deepcopy(config)
    c.reward.custom_reward_function.path = str(path)
    c.reward.custom_reward_function.reward_kwargs = reward_kwargs
    return c


class CharTokenizer:
    """Decodes token ids that are character codes: all the naive manager
    asks of a tokenizer."""

    def decode(self, ids: torch.Tensor, skip_special_tokens: bool = True) -> str:
        return "".join(chr(i) for i in ids.tolist() if i != 0)


def batch(responses: list[str], truths: list[str], prompt: str = "q?") -> DataProto:
    """A rollout batch as the reward loop receives it: left-padded prompts,
    right-padded responses, and the dataset's non-tensor fields."""
    width = max(len(r) for r in responses) + 1
    ids = torch.zeros(len(responses), width, dtype=torch.long)
    mask = torch.zeros(len(responses), len(prompt) + width, dtype=torch.long)
    for i, r in enumerate(responses):
        ids[i, : len(r)] = torch.tensor([ord(c) for c in r], dtype=torch.long)
        mask[i, : len(prompt) + len(r)] = 1
    prompts = torch.tensor([[ord(c) for c in prompt]] * len(responses), dtype=torch.long)
    return DataProto.from_dict(
        tensors={"prompts": prompts, "responses": ids, "attention_mask": mask},
        non_tensors={
            "data_source": np.array(["gsm8k"] * len(responses), dtype=object),
            "reward_model": np.array([{"ground_truth": t} for t in truths], dtype=object),
            "extra_info": np.array([{"index": i} for i in range(len(responses))], dtype=object),
        },
    )


def run_reward_loop(manager: Any, data: DataProto) -> list[dict[str, Any]]:
    """What RewardLoopWorker.compute_score_batch does: one run_single task
    per response, all gathered at once on the manager's event loop."""

    async def all_at_once() -> list[dict[str, Any]]:
        tasks = [manager.run_single(data[i : i + 1]) for i in range(len(data))]
        return list(await asyncio.gather(*tasks))

    results: list[dict[str, Any]] = manager.loop.run_until_complete(all_at_once())
    return results


@pytest.fixture
def event_loop_set() -> Iterator[None]:
    """A current event loop for the manager (verl's get_event_loop takes it)."""
    loop = asyncio.new_event_loop()
    asyncio.set_event_loop(loop)
    yield
    asyncio.set_event_loop(None)
    loop.close()


def test_verl_loads_the_example_and_gets_its_dict_form(verl_config: DictConfig) -> None:
    fn = get_custom_reward_fn(verl_config)
    assert fn is not None
    result = fn(
        data_source="gsm8k", solution_str="so #### 42", ground_truth="42", extra_info={"index": 0}
    )
    assert result == {"score": by_hand(HI, HI), "g1": HI, "g2": HI}
    assert fn(data_source="gsm8k", solution_str="41", ground_truth="42", extra_info={}) == {
        "score": by_hand(LO, LO),
        "g1": LO,
        "g2": LO,
    }


def test_the_old_top_level_key_is_not_read_by_verl(verl_config: DictConfig, root: Path) -> None:
    # What docs/python.md once said to set: verl 0.9's loader never looks
    # there, and main_ppo does not migrate it, so the formula would be unused.
    old = copy.deepcopy(verl_config)
    old.reward.custom_reward_function.path = None
    old.custom_reward_function.path = str(root / "examples" / "verl" / "derl_reward.py")
    old.custom_reward_function.name = "compute_score"
    assert get_custom_reward_fn(old) is None
    # And the batch reward manager the old docs named is gone.
    with pytest.raises(ValueError, match="Unknown reward manager: batch"):
        get_reward_manager_cls("batch")


def test_the_naive_manager_scores_many_responses_at_once(
    verl_config: DictConfig, event_loop_set: None
) -> None:
    manager = load_reward_manager(verl_config, CharTokenizer())
    assert type(manager).__name__ == "NaiveRewardManager"
    responses = ["#### 42", "#### 41", "42", "work: 6*7 #### 42", "#### 7", ""] * 8
    truths = ["42", "42", "42", "42", "7", "42"] * 8
    results = run_reward_loop(manager, batch(responses, truths))
    expected = [(HI, HI), (LO, HI), (LO, LO), (HI, HI), (HI, HI), (LO, LO)] * 8
    for result, (g1, g2) in zip(results, expected, strict=True):
        assert result["reward_score"] == by_hand(g1, g2)
        # verl logs every key of the dict beside the score.
        assert result["reward_extra_info"] == {"score": by_hand(g1, g2), "g1": g1, "g2": g2}


REWARD_MODEL_FILE = """
import derl.verl

def judged(solution_str, reward_router_address, reward_model_tokenizer, extra_info):
    # A callable that would ask the reward model at the router's address.
    assert reward_model_tokenizer == "rm-tokenizer", reward_model_tokenizer
    return float(reward_router_address == "127.0.0.1:8000" and "num_turns" in extra_info)

def long_enough(solution_str, min_chars):
    return float(len(solution_str) >= min_chars)

compute_score = derl.verl.compute_score(
    "0.5 * g1 + 0.5 * g2",
    primitives={"g1": judged, "g2": long_enough},
    domain="paper_math",
    clip=True,
)
"""


def test_reward_model_keywords_and_reward_kwargs_reach_the_callables(
    verl_config: DictConfig, tmp_path: Path, event_loop_set: None
) -> None:
    path = tmp_path / "rm_reward.py"
    path.write_text(REWARD_MODEL_FILE)
    config = with_reward_file(verl_config, path, min_chars=3)
    # The reward loop passes these two when a reward model is on.
    manager = load_reward_manager(
        config,
        CharTokenizer(),
        reward_router_address="127.0.0.1:8000",
        reward_model_tokenizer="rm-tokenizer",
    )
    results = run_reward_loop(manager, batch(["abcd", "ab"], ["", ""]))
    assert [r["reward_score"] for r in results] == [0.5 * HI + 0.5 * HI, 0.5 * HI + 0.5 * LO]


def test_unknown_reward_kwargs_are_refused(
    verl_config: DictConfig, root: Path, event_loop_set: None
) -> None:
    example = root / "examples" / "verl" / "derl_reward.py"
    fn = get_custom_reward_fn(with_reward_file(verl_config, example, format_weight=0.5))
    assert fn is not None
    with pytest.raises(derl.InputError, match="keyword `format_weight`.* no primitive") as e:
        fn(data_source="gsm8k", solution_str="#### 42", ground_truth="42", extra_info={})
    assert e.value.column == "format_weight"
    # The batch manager's keywords say what became of it.
    with pytest.raises(derl.InputError, match="no batch reward manager"):
        fn(solution_strs=["#### 42"], ground_truths=["42"])


def module_score(root: Path) -> derl.verl.ComputeScore:
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "derl_reward", root / "examples" / "verl" / "derl_reward.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    # Registered, so that its callables pickle by reference.
    sys.modules["derl_reward"] = module
    spec.loader.exec_module(module)
    score: derl.verl.ComputeScore = module.compute_score
    return score


def test_concurrent_calls_each_get_their_own_values(root: Path) -> None:
    # verl's naive manager runs compute_score in a thread pool; the scorer
    # releases the GIL, so calls overlap. Every answer must be its own input's.
    score = module_score(root)
    inputs = [(f"#### {i % 7}", str(i % 3)) for i in range(400)]

    def one(item: tuple[str, str]) -> dict[str, float]:
        return score(solution_str=item[0], ground_truth=item[1])

    with ThreadPoolExecutor(max_workers=8) as pool:
        results = list(pool.map(one, inputs))
    for (solution, truth), result in zip(inputs, results, strict=True):
        g1 = HI if solution.endswith(" " + truth) else LO
        assert result == {"score": by_hand(g1, HI), "g1": g1, "g2": HI}


def test_the_batch_call_checks_its_lists(root: Path) -> None:
    score = module_score(root)
    results = score.batch(["#### 42", "#### 41"], ground_truths=["42", "42"])
    assert [r["score"] for r in results] == [by_hand(HI, HI), by_hand(LO, HI)]
    cases: list[tuple[tuple[Any, ...], dict[str, Any], str]] = [
        (("#### 42",), {}, "solution_strs: expected a list with one entry per response, found str"),
        ((["#### 42"],), {"ground_truths": "42"}, "ground_truths: expected a list .* found str"),
        (
            (["a", "b"],),
            {"ground_truths": ["42"]},
            "ground_truths has 1 entries; solution_strs has 2",
        ),
        ((["a", "b"],), {"data_sources": ["x", "y", "z"]}, "data_sources has 3 entries"),
        (([b"#### 42"],), {}, "solution_strs, row 0: expected a response's text"),
        ((["a"],), {"extra_infos": {"index": 0}}, "extra_infos: expected a list"),
    ]
    for args, kwargs, match in cases:
        with pytest.raises(derl.InputError, match=match):
            score.batch(*args, **kwargs)
    with pytest.raises(derl.InputError, match="solution_str: expected the text of one response"):
        score(solution_str=["#### 42"])  # type: ignore[arg-type]


def test_compute_score_pickles(root: Path) -> None:
    score = module_score(root)
    back = pickle.loads(pickle.dumps(score))
    assert back(solution_str="#### 1", ground_truth="1") == score(
        solution_str="#### 1", ground_truth="1"
    )
