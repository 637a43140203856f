"""YAML studies: validated study files, sweeps, batch co-simulation, resumable storage, reports.

Modules: :mod:`~studies.schema` (the study file, its cells and twins), :mod:`~studies.api`
(``sightline.Study``, ``load_results``),
:mod:`~studies.executors` (local pool / Ray),
:mod:`~studies.storage` (the study folder), :mod:`~studies.evaluate` (streaming scoring and
per-cell statistics), :mod:`~studies.runner` (the orchestration) and :mod:`~studies.report`.
"""
