"""Multi-run experiments, each a plan over the shared flow: the paper's experiment
(``reproduce``, its report in ``reproduce_report``, training curves over seeds in
``curves``) and the transfer study (``transfer``, its report in ``transfer_report``).
What they share with the sweeps lies below both: the seed rules, checks and held-out
evaluation in :mod:`fdm_explorer.protocol`, the run record (output folder, header, result
files) in :mod:`fdm_explorer.files`, statistics and formats in
:mod:`fdm_explorer.reports.summary`. ``common`` only re-exports what the frozen shipping
scripts import from it.
"""
