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
# episode tens of steps.  Small rollouts (128 moves per update with 2 workers), a learning rate
# between the 3e-4 that barely moved the policy in 1152 moves and the 2e-3 (20 epochs, no entropy
# bonus) that collapsed it after 5000 (docs/learning.md), a short discount over moves.  Training episodes are cut at 90 s of simulated time and 12 moves (the expert needs 8-81 s); evaluation uses the registered 240 s.
# The starts of training episodes follow the curriculum below; evaluations use the task's own.
HexDoorLocateHandleGuarded-v0:
  <<: *default
  n_timesteps: 10240
  n_steps: 64
  batch_size: 64
  n_epochs: 20
  gamma: 0.95
  gae_lambda: 0.9
  learning_rate: 2.0e-3
  # Run 6's settings (docs/learning.md): the runs that added an entropy bonus, the search box
  # or reversal starts (8-10) learned less; run 11 with these learned as run 6 did.
  ent_coef: 0.0
  max_episode_steps: 12
  env_kwargs:
    horizon_steps: 4500
    # The searcher's features and the tared wrench only: the 49 proprioceptive floats vary from
    # move to move and cost a small-data learner its signal.
    base_observation: false
    contact_history: 2
    search_box: null
    easy_reversal: 0.0
    # Success and the time cost only: the shaping term (the tool's distance to the turning pose)
    # pulls a policy in the gap forward and down, off the lever's height, and a sweep from there
    # feels no neck (run 14: 1 of 267 in-gap starts succeeded with it, docs/learning.md).
    w_goal: 0.0
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  # A reverse curriculum over the env's start stages, one decision at a time (train/curriculum.py,
  # staged): without a curriculum PPO met no success in 52 episodes; with one jump from the gap to
  # the task's own start (two decisions more) runs 6 and 11 fell from 65 % to 15-27 %.
  curriculum:
    staged: true
    focus: 0.6
    advance_at: 0.8
    window: 20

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
