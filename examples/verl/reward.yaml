# The reward keys of verl 0.9's PPO trainer config for a derl formula. Merge
# them into the config, or give them on the command line:
#
#   python -m verl.trainer.main_ppo ... \
#     reward.custom_reward_function.path=examples/verl/derl_reward.py \
#     reward.custom_reward_function.name=compute_score
#
# They live under `reward:`. The top-level `custom_reward_function:` of older
# verl releases is still in verl's config but main_ppo never reads it: a path
# set there is silently ignored and verl's default scorer is used instead.
reward:
  custom_reward_function:
    path: examples/verl/derl_reward.py
    name: compute_score
    # Passed to compute_score on every call, and from it to the primitive
    # callables that declare them; a key no callable declares is refused.
    reward_kwargs: {}
  reward_manager:
    # The reward loop's per-response manager (verl 0.9 has no "batch" one).
    source: register
    name: naive
