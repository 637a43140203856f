"""The base layer every Sightline package may import, and which imports none of them.

- :mod:`core.errors`: the user-input error hierarchy the CLI turns into ``error: ...`` and exit 2.
- :mod:`core.config`: the one frozen pydantic base, the one ``--set`` parser and the one
  validation-error formatter.
- :mod:`core.outputs`: the output checks every command makes before any work (a symlink, the wrong
  kind of thing, an unwritable place), names that are names, paths kept inside their root.
- :mod:`core.kernel_cache`: where numba caches the compiled kernels (a per-user folder, or nowhere).
- :mod:`core.pool`: the one process pool (spawned workers, one compute thread each).
- :mod:`core.qcar`: the one definition of the vehicle's size (the Quanser QCar's, with its source).
- :mod:`core.tables`: the one data contract (table columns, ``meta.json``) and the one reader of a
  data folder.
- :mod:`core.writing`: the one writer (atomic writes: temporary file beside the destination, fsync,
  rename) every file Sightline writes goes through.
"""
