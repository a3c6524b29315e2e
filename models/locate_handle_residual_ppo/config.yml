algo: ppo
env_id: HexDoorLocateHandle-v0
seed: 2
n_timesteps: 150000
n_envs: 2
policy: MlpPolicy
normalize:
  norm_obs: true
  norm_reward: true
hyperparams:
  n_steps: 2048
  batch_size: 256
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 5.0e-05
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: dict(log_std_init=-3.0, net_arch=dict(pi=[256, 256], vf=[256, 256]))
  target_kl: 0.01
env_kwargs: {}
max_episode_steps: null
residual:
  enabled: true
  scale: 0.3
  observe_expert_action: true
resumed_from: null
eval:
  freq: 75000
  episodes: 2
checkpoints:
  freq: 25000
  replay_buffer: false
vec_env: auto
device: cpu
threads: 1
tensorboard: TensorBoard event files in the run folder
versions:
  python: 3.11.7
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  mujoco: 4.0.1
  numpy: 2.4.6
