algo: ppo
env_id: HexDoorLocateHandleGuarded-v0
seed: 1
n_timesteps: 9216
n_envs: 2
policy: mirror
normalize:
  norm_obs: true
  norm_reward: true
hyperparams:
  n_steps: 64
  batch_size: 64
  n_epochs: 20
  gamma: 0.95
  gae_lambda: 0.9
  learning_rate: 0.002
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))
env_kwargs:
  horizon_steps: 4500
  base_observation: false
  contact_history: 2
  search_box: null
  easy_reversal: 0.5
  stage_handle_distance:
  - 0.2
  - 1.5
  w_goal: 10
  goal_metric: below
max_episode_steps: 12
frame_stack: 1
curriculum:
  start_share: 0.0
  step: 0.25
  advance_at: 0.8
  window: 20.0
  staged: 1.0
  focus: 0.6
  level: 1.0
residual: null
resumed_from: null
init: null
eval:
  freq: 0
  episodes: 5
checkpoints:
  freq: 1024
  replay_buffer: false
vec_env: auto
device: cpu
threads: 1
tensorboard: 'tensorboard is not installed: no TensorBoard logs (pip install -e ''.[tensorboard]'')'
versions:
  python: 3.11.7
  mujoco: 4.1.0
  numpy: 2.4.6
  gymnasium: 1.4.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
