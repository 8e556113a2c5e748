# The project's tuned SAC settings (fdm_explorer/learning/settings.py's defaults, those of
# the shipped agents: data/agents/sac-*-level3.json "config") in the RL Zoo's format, for
# the registered ids. docs/zoo.md gives the commands, e.g.
#   python -m rl_zoo3.train --algo sac --env fdm_explorer/Explorer-v0 \
#     --gym-packages fdm_explorer --num-threads 1 \
#     --conf-file fdm_explorer/learning/hyperparams/zoo-sac.yml
# train_freq and gradient_steps count steps of the vector env (n_envs episodes a step), as
# in fdm-explorer train. The Zoo steps n_envs copies of the env (DummyVecEnv), where
# fdm-explorer train steps one batched vector env.
fdm_explorer/Explorer-v0:
  n_timesteps: !!float 4e5
  policy: 'MlpPolicy'
  n_envs: 32
  learning_rate: !!float 1e-3
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 2
  ent_coef: 'auto'
  target_entropy: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], activation_fn=nn.ReLU)"
  env_kwargs:
    level: 3

fdm_explorer/ExplorerF16Twin-v0:
  n_timesteps: !!float 4e5
  policy: 'MlpPolicy'
  n_envs: 32
  learning_rate: !!float 1e-3
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 2
  ent_coef: 'auto'
  target_entropy: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], activation_fn=nn.ReLU)"
  env_kwargs:
    level: 3

# JSBSim: ~600 agent steps/s on a core (docs/jsbsim.md); the shipped agent was fine-tuned
# from the twin's for 300 000 steps (data/agents/sac-jsbsim-level3.json), which the Zoo's
# -i (--trained-agent) does from a Zoo run of the twin.
fdm_explorer/ExplorerF16-v0:
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  n_envs: 32
  learning_rate: !!float 1e-3
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 2
  ent_coef: 'auto'
  target_entropy: 'auto'
  policy_kwargs: "dict(net_arch=[128, 128], activation_fn=nn.ReLU)"
  env_kwargs:
    level: 3
