"""A derl formula as verl's custom reward function (verl 0.9's reward loop).

verl imports this file from ``reward.custom_reward_function.path`` and calls
its ``compute_score`` once per response, by keyword (``examples/verl/
reward.yaml`` holds the config keys). The two callables compute the paper
formula's primitives from the decoded response; the formula says how they
combine, and its range is proven when this file is imported.
"""

from __future__ import annotations

import re

import derl.verl

_ANSWER = re.compile(r"####\s*(-?[0-9][0-9,]*(?:\.[0-9]+)?)")


def correct(solution_str: str, ground_truth: str) -> float:
    """1 when the last ``#### NUMBER`` of the response is the ground truth."""
    answers = _ANSWER.findall(solution_str)
    return float(bool(answers) and answers[-1].replace(",", "") == str(ground_truth))


def formatted(solution_str: str) -> float:
    """1 when the response gives its answer after ``####``."""
    return float(_ANSWER.search(solution_str) is not None)


compute_score = derl.verl.compute_score(
    "0.8 * g1 + 0.2 * g2",
    primitives={"g1": correct, "g2": formatted},
    domain="paper_math",
    # paper_math declares [1e-6, 1 + 1e-6]: clamp the 0/1 callables into it.
    clip=True,
)
