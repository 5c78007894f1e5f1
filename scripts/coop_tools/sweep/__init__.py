"""Studies: parameter sweeps and Monte Carlo over scenarios, run on ``dask.distributed``.

``spec`` (the study file), ``cases`` (expansion and validation, case ids), ``worker`` (what a
Dask worker runs), ``store`` (the per-case folders), ``run`` (the cluster and the futures),
``table``, ``figures``, ``report`` (results), ``cli`` (``scripts/coop sweep``), ``bench``.
"""
