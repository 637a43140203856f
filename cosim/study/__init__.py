"""YAML studies: validated study files, sweeps, batch co-simulation, resumable storage, reports.

Modules: :mod:`~cosim.study.schema` (the study file), :mod:`~cosim.study.sweep` (cells),
:mod:`~cosim.study.perception`
(how frames get their sensed features), :mod:`~cosim.study.executors` (local pool / Ray),
:mod:`~cosim.study.storage` (the study folder), :mod:`~cosim.study.evaluate` (streaming scoring and
per-cell statistics), :mod:`~cosim.study.runner` (the orchestration) and :mod:`~cosim.study.report`.
"""
