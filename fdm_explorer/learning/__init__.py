"""Training SAC (the only place stable-baselines3 and torch are imported, besides
:mod:`fdm_explorer.policies.agents`, which loads a trained agent): the settings, their
files, checks and command-line options (``settings``), the run (``train``), its callbacks
(``callbacks``), checkpoints (``checkpoint``), fine-tuning (``finetune``), the SB3
vector-env adapter (``vec_env``), the one place SB3's internals are touched
(``sb3_internals``) and the shipped settings files (``hyperparams/*.toml``).
"""
