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

# The decision-level handle search with the continuous move (direction, log-distance, speed).  Every
# move costs seconds of simulation, so each env step gets several gradient steps; run 6's
# observation (the searcher's features and the tared wrench) and the start-state curriculum.
HexDoorLocateHandleGuarded-v0:
  <<: *default
  n_timesteps: 10240
  n_envs: 2
  learning_starts: 256
  batch_size: 128
  buffer_size: 20000
  gamma: 0.95
  gradient_steps: 4
  learning_rate: 1.0e-3
  max_episode_steps: 12
  env_kwargs:
    action_mode: continuous
    horizon_steps: 4500
    base_observation: false
    contact_history: 2
    search_box: null
    easy_reversal: 0.0
  policy_kwargs: "dict(net_arch=[128, 128])"
  curriculum:
    start_share: 0.0
    step: 0.25
    advance_at: 0.6
    window: 20
