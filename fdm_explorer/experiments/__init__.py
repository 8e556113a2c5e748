"""Multi-run experiments, each a plan over the shared flow: the paper's experiment
(``reproduce``) and the transfer study (``transfer``).
"""
