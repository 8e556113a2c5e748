"""Training SAC (the only place stable-baselines3 and torch are imported, besides
:mod:`fdm_explorer.policies.agents`, which loads a trained agent): settings and the run
(``train``), its callbacks (``callbacks``), fine-tuning (``finetune``), the SB3 vector-env
adapter (``vec_env``) and the shipped settings files (``hyperparams/*.toml``).
"""
