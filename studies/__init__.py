"""YAML studies: validated study files, sweeps, batch co-simulation, resumable storage, reports.

Modules: :mod:`~studies.schema` (the study file, its cells and twins), :mod:`~studies.api`
(``sightline.Study``, ``load_results``),
:mod:`~studies.executors` (local pool / Ray),
:mod:`~studies.storage` (the study folder), :mod:`~studies.evaluate` (streaming scoring and
per-cell statistics), :mod:`~studies.answer` and :mod:`~studies.runs_table` (the paired effects
and the long per-run table behind them), :mod:`~studies.runner` (the orchestration) and
:mod:`~studies.report`.
"""
