# PPO hyperparameters, rl-baselines3-zoo style: one entry per env id, shared defaults by anchor.
#
# Run keys: n_timesteps, policy, n_envs, normalize (true/false or VecNormalize kwargs),
# env_kwargs (for gym.make), max_episode_steps.  Every other key is a PPO argument;
# learning_rate and clip_range may be "lin_<value>" (linear decay), policy_kwargs a
# "dict(...)" string as in the zoo.  `residual:` holds the overrides for `--residual`
# runs (train/residual.py): its `scale` and `observe_expert_action` configure the wrapper,
# the rest replaces the entry's values.
#
# Untuned starting points: nothing here has been trained to convergence yet.

default: &default
  policy: MlpPolicy
  n_envs: 2              # SubprocVecEnv; the project's machines have 2 cores
  normalize: true        # VecNormalize (obs and reward), saved as vecnormalize.pkl
  n_steps: 2048          # per env: 82 s of simulated time per env per update
  batch_size: 256
  n_epochs: 10
  gamma: 0.995           # ~4 s horizon at 20 ms steps
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  # Small initial action noise: a unit of action is 0.1 m/s; the door tolerates little.
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"
  residual:
    scale: 0.3
    observe_expert_action: true
    # The correction starts near zero (the expert alone) with small noise.
    policy_kwargs: "dict(log_std_init=-2.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))"

HexDoorLocateHandle-v0:
  <<: *default
  n_timesteps: !!float 3e6

HexDoorLocateDoor-v0:
  <<: *default
  n_timesteps: !!float 3e6

# The 50 Hz phase envs with the sensor-only search memory in the observation
# (hexdoor_env/contact_memory.py): the targets of behaviour cloning at 50 Hz.
HexDoorLocateHandleMemory-v0:
  <<: *default
  n_timesteps: !!float 3e6

HexDoorLocateDoorMemory-v0:
  <<: *default
  n_timesteps: !!float 3e6

HexDoor-v0:
  <<: *default
  n_timesteps: !!float 1e7
  gamma: 0.998

# Decision-level handle search (hexdoor_env/guarded_envs.py): one step is one guarded move, an
# episode tens of steps.  The recipe of models/locate_handle_guarded_ppo_scratch (run 32 of
# docs/learning.md, which gives each setting's measured reason and what was tried instead).
# Training episodes are cut at 90 s of simulated time and 12 moves; evaluations use the
# registered 240 s and the task's own start.
HexDoorLocateHandleGuarded-v0:
  <<: *default
  policy: mirror  # train/mirror.py: the two handle sides are mirror images
  n_timesteps: 9216
  n_steps: 64  # 128 moves per update with 2 workers
  batch_size: 64
  n_epochs: 20
  gamma: 0.95
  gae_lambda: 0.9
  learning_rate: 2.0e-3
  ent_coef: 0.0
  max_episode_steps: 12
  env_kwargs:
    horizon_steps: 4500
    # The searcher's features and the tared wrench only (not the 49 proprioceptive floats).
    base_observation: false
    contact_history: 2
    search_box: null
    easy_reversal: 0.5  # half the in-gap starts first sweep the wrong way
    stage_handle_distance: [0.2, 1.5]  # the task's handle distances in every start stage
    # Shaping toward the turning pose in the lever's plane, plus the depth below it.
    w_goal: 10.0
    goal_metric: below
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  # A staged reverse curriculum over the env's start stages (train/curriculum.py), from the
  # in-gap stage (level 1).
  curriculum:
    staged: true
    focus: 0.6
    advance_at: 0.8
    window: 20
    level: 1

HexDoorLocateDoorGuarded-v0:
  <<: *default
  n_timesteps: 8000
  n_steps: 64
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  ent_coef: 0.01
  max_episode_steps: 25
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]))"
