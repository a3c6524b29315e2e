# SAC hyperparameters, rl-baselines3-zoo style: one entry per env id, shared defaults by anchor.
#
# Run keys: n_timesteps, policy, n_envs, normalize (true/false or VecNormalize kwargs),
# env_kwargs (for gym.make), max_episode_steps.  Every other key is a SAC argument;
# learning_rate may be "lin_<value>", policy_kwargs a "dict(...)" string as in the zoo.
# `residual:` holds the overrides for `--residual` runs (train/residual.py).
#
# Untuned starting points: nothing here has been trained to convergence yet.

default: &default
  policy: MlpPolicy
  n_envs: 1
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: 3.0e-4
  buffer_size: 300000    # float64 observations: ~0.25 GB
  batch_size: 256
  learning_starts: 10000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: "dict(net_arch=[256, 256])"
  residual:
    # SAC's exploration is state-dependent and starts wide, and its first learning_starts
    # steps are uniform random corrections: keep the correction's reach small.
    scale: 0.1
    observe_expert_action: true
    learning_starts: 2000

HexDoorLocateHandle-v0:
  <<: *default
  n_timesteps: !!float 1e6

HexDoorLocateDoor-v0:
  <<: *default
  n_timesteps: !!float 1e6

HexDoor-v0:
  <<: *default
  n_timesteps: !!float 3e6
  gamma: 0.995
