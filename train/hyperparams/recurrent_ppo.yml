# RecurrentPPO (sb3-contrib, MlpLstmPolicy) hyperparameters, rl-baselines3-zoo style: one entry per
# env id, shared defaults by anchor.
#
# Run keys: n_timesteps, policy, n_envs, normalize (true/false or VecNormalize kwargs),
# env_kwargs (for gym.make), max_episode_steps, frame_stack.  Every other key is a RecurrentPPO
# argument; learning_rate and clip_range may be "lin_<value>" (linear decay), policy_kwargs a
# "dict(...)" string as in the zoo, with the LSTM's sizes (lstm_hidden_size, n_lstm_layers,
# shared_lstm, enable_critic_lstm).  No `residual:` section: `--residual` runs need a
# feed-forward model (train/residual.py feeds its model one frame and no LSTM state).
#
# Why an LSTM here: an MLP has no memory of where it has already searched (docs/learning.md),
# and the handle's side is unobservable until the tool touches it.
#
# Untuned starting points: nothing here has been trained to convergence yet.

default: &default
  policy: MlpLstmPolicy
  n_envs: 2              # SubprocVecEnv; the project's machines have 2 cores
  normalize: true        # VecNormalize (obs and reward), saved as vecnormalize.pkl
  n_steps: 2048          # per env: 41 s of simulated time per env per update
  batch_size: 256        # env steps per minibatch (cut into per-episode sequences)
  n_epochs: 10
  gamma: 0.995           # ~4 s horizon at 20 ms steps
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  # Separate actor and critic LSTMs of 128 units (sb3-contrib's default is 256: slower on 2 cores),
  # a 256-unit layer after each; small initial action noise as in ppo.yml.
  policy_kwargs: "dict(log_std_init=-1.0, lstm_hidden_size=128, n_lstm_layers=1, shared_lstm=False,
    enable_critic_lstm=True, net_arch=dict(pi=[256], vf=[256]))"

HexDoorLocateHandle-v0:
  <<: *default
  n_timesteps: !!float 3e6

HexDoorLocateDoor-v0:
  <<: *default
  n_timesteps: !!float 3e6

HexDoor-v0:
  <<: *default
  n_timesteps: !!float 1e7
  gamma: 0.998
