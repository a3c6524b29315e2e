algo: bc
bc_target: ppo
env_id: HexDoorLocateDoorGuarded-v0
env_kwargs:
  base_observation: false
dataset:
  id: hexdoor/locate-door-guarded/scripted-v0
  max_episode_steps: 60
  root: out/datasets
  episodes: 30
  steps: 243
  suite: paper
  policy: policies.guarded_search:door_search_compact
  code_permalink: 39eaf7c43d5e6f7ca1bbb03b17604373bd9256fb
normalize:
  norm_obs: true
  clip_obs: 10.0
  clip_reward: 10.0
  gamma: 0.99
  epsilon: 1.0e-08
  norm_reward: true
seed: 0
bc:
  epochs: 300
  batch_size: 32
  lr: 0.001
  loss: categorical nll
policy: MlpPolicy
hyperparams:
  n_steps: 64
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.01
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[128, 128], vf=[128, 128]))
frame_stack: 1
device: cpu
threads: 1
versions:
  python: 3.11.7
  mujoco: 4.1.0
  numpy: 2.4.6
  gymnasium: 1.4.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
