"""Multi-run experiments on Ray (``fdm-explorer sweep``, ``fdm-explorer report``): the
sweep file and its grid (:mod:`~fdm_explorer.sweeps.grid`), one trial as a worker runs it
(:mod:`~fdm_explorer.sweeps.trial`), the Ray driver (:mod:`~fdm_explorer.sweeps.execute`)
and the Ray it runs on (:mod:`~fdm_explorer.sweeps.cluster`: ``--address``, CPUs), the
sweep folder and its lock (:mod:`~fdm_explorer.sweeps.folder`), the checks made before
anything runs or is reported (:mod:`~fdm_explorer.sweeps.checks`), the results table
(:mod:`~fdm_explorer.sweeps.table`), the statistics
(:mod:`~fdm_explorer.sweeps.stats`, rliable) and the report
(:mod:`~fdm_explorer.sweeps.report`). Ray and rliable are the optional extra
``pip install fdm-explorer[sweep]``; nothing outside this package imports them, and no
module here imports them before they are needed."""
