# Search spaces of `hexdoor tune --algo ppo` (train/tune.py): one entry per env id, as in ppo.yml;
# an env id without an entry takes `default`.
#
# Format of an entry: {param: {loguniform: [lo, hi]} | {uniform: [lo, hi]} | {choice: [...]} | {randint: [lo, hi]}}
#   loguniform: a float, uniform in log between lo and hi (0 < lo < hi)
#   uniform:    a float, uniform between lo and hi (lo < hi)
#   choice:     one of the listed values (numbers, strings, booleans, null)
#   randint:    an integer, lo <= value < hi (hi excluded, as in Ray Tune)
# A param is a key of the env's ppo.yml entry or an argument of PPO (n_steps, batch_size, ...);
# what is not searched comes from ppo.yml and `hexdoor tune --hyperparams`. Each trial is a
# `hexdoor train` run with the sampled values as `--hyperparams` overrides.

default: &default
  learning_rate: {loguniform: [1.0e-5, 1.0e-3]}
  n_epochs: {choice: [5, 10, 20]}
  gamma: {choice: [0.99, 0.995, 0.998]}
  gae_lambda: {uniform: [0.9, 0.98]}
  ent_coef: {loguniform: [1.0e-6, 1.0e-2]}
  clip_range: {choice: [0.1, 0.2, 0.3]}

# Decision-level handle search (one step is one guarded move, episodes of at most 12 moves):
# short horizons and large steps around the yml's recipe (run 32: gamma 0.95, gae_lambda 0.9,
# learning_rate 2e-3, n_epochs 20, ent_coef 0).
HexDoorLocateHandleGuarded-v0:
  learning_rate: {loguniform: [3.0e-4, 5.0e-3]}
  n_epochs: {choice: [10, 20, 30]}
  gamma: {uniform: [0.9, 0.99]}
  gae_lambda: {uniform: [0.8, 0.98]}
  ent_coef: {choice: [0.0, 1.0e-3, 1.0e-2]}
  clip_range: {choice: [0.1, 0.2, 0.3]}
