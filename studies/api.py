"""The study as a Python object: :class:`Study` (load or build, validate, ``.run(out)``) and
:func:`load_results` (a finished study folder as pandas frames).

The command line is a thin layer over the same objects: ``sightline study run FILE`` is
``Study.load(FILE).run(out)``.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import pandas as pd

from sightline.core.errors import ConfigError
from sightline.core.tables import FRAMES_FILE, RUNS_FILE, SCORES_FILE
from sightline.studies.schema import StudySpec, load_study
from sightline.studies.storage import StudyDir


class Study(StudySpec):
    """A study: the fields of a study file (:class:`~sightline.studies.schema.StudySpec`), validated when
    the object is built, plus what to do with it.

    Build one from keyword arguments (``Study(name="mine", networks=("cross4",), runs=40, ...)``, the
    same keys as the YAML file) or from a file or shipped study (:meth:`load`); a bad field raises
    pydantic's ``ValidationError``, :meth:`load` a one-line :class:`ConfigError`."""

    @classmethod
    def load(cls, source: str | Path) -> Study:
        """A study file (path) or a shipped study by name (``"quickstart"``), validated once; the first
        problem is a one-line :class:`ConfigError` naming the file and the field."""
        return load_study(source, cls)

    def run(
        self,
        out: str | Path,
        *,
        executor: str | None = None,
        workers: int | None = None,
        address: str | None = None,
        resume: bool = False,
        force: bool = False,
        report: bool = True,
        progress: bool = False,
    ) -> StudyResults:
        """Run the study into folder ``out`` (new or empty; ``resume=True`` continues one this study
        started, and just reads one it finished; ``force=True`` removes the study there first) and
        return its :class:`StudyResults`. ``executor``, ``workers`` and ``address`` override the
        study's ``execution`` section."""
        from sightline.studies.runner import run_study
        from sightline.studies.storage import StudyFinished

        try:
            root = run_study(
                self, Path(out), executor, workers, address, resume, report, progress, force=force
            )
        except StudyFinished:
            root = Path(out)
        return load_results(root)


class StudyResults:
    """A finished study folder (``sightline study run`` or :meth:`Study.run`), read lazily.

    Every table is a pandas DataFrame whose rows carry the ``cell`` they belong to:
    ``summary`` (``summary.csv``, one row per cell), ``runs`` (every cell's ``runs.parquet``),
    ``frames`` (every cell's ``frames.parquet``; large), ``outcomes`` (per run and model: the
    run-level warning, time to accident and label, ``per_run_<kind>.parquet``), ``scores`` (per frame
    and model) and ``cells`` (the cells' ids, networks and swept values); ``manifest`` is the resolved
    study, seeds and versions (``manifest.json``) as a dict."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self._store = StudyDir(self.folder)
        self.manifest: dict[str, Any] = self._store.read_manifest()

    def __repr__(self) -> str:
        return f"StudyResults({str(self.folder)!r}, cells={len(self.cell_ids)})"

    @property
    def cell_ids(self) -> list[str]:
        """The cells' ids, in sweep order."""
        return [str(c["id"]) for c in self.manifest["cells"]]

    @functools.cached_property
    def cells(self) -> pd.DataFrame:
        """One row per cell: ``cell``, ``network`` and each swept key's value."""
        return pd.DataFrame(
            [
                {"cell": c["id"], "network": c["network"], **c.get("values", {})}
                for c in self.manifest["cells"]
            ]
        )

    @functools.cached_property
    def summary(self) -> pd.DataFrame:
        """``summary.csv``: one row per cell (metrics with their CIs, warning time, sensing shares)."""
        path = self.folder / "summary.csv"
        if not path.is_file():
            raise ConfigError(f"{path}: not found (the study has not finished; run it with resume=True)")
        return pd.read_csv(path)

    def _per_cell(self, name: str) -> pd.DataFrame:
        parts = []
        for cell in self.cell_ids:
            path = self._store.dataset_dir(cell) / name
            if path.is_file():
                parts.append(pd.read_parquet(path).assign(cell=cell))
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["cell"])

    @functools.cached_property
    def runs(self) -> pd.DataFrame:
        """Every cell's runs (:data:`core.tables.RUN_COLUMNS` plus ``cell``)."""
        return self._per_cell(RUNS_FILE)

    @functools.cached_property
    def frames(self) -> pd.DataFrame:
        """Every cell's frame rows (:data:`core.tables.FRAME_LAYOUTS` plus ``cell``)."""
        return self._per_cell(FRAMES_FILE)

    @functools.cached_property
    def scores(self) -> pd.DataFrame:
        """Every cell's streamed scores (``model``, keys, ``probability``, ``mode``, ``cell``)."""
        return self._per_cell(SCORES_FILE)

    @functools.cached_property
    def outcomes(self) -> pd.DataFrame:
        """Per run and model: the run-level outcome at the study's threshold (``per_run_<kind>.parquet``
        of each cell; ``model`` and ``cell`` columns)."""
        parts = []
        for cell in self.cell_ids:
            folder = self._store.dataset_dir(cell)
            for path in sorted(folder.glob("per_run_*.parquet")):
                parts.append(pd.read_parquet(path).assign(cell=cell))
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=["model", "cell"])


def load_results(folder: str | Path) -> StudyResults:
    """The results of the study in ``folder``; a folder without ``manifest.json`` is a one-line
    :class:`~sightline.core.errors.DataError`."""
    return StudyResults(Path(folder))
