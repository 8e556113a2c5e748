"""Multi-run experiments, each a plan over the shared flow: the paper's experiment
(``reproduce``, its report in ``reproduce_report``, training curves over seeds in
``curves``) and the transfer study (``transfer``, its report in ``transfer_report``).
What they share (held-out evaluation of a spec, seed and output-folder checks, run header
and versions, statistics over seeds, result writing) is in ``common``.
"""
