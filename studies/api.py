"""The study as a Python object: :class:`Study` (load or build, validate, ``.run(out)``) and
:func:`load_results` (a finished study folder as pandas frames).

The command line is a thin layer over the same objects: ``sightline study run FILE`` is
``Study.load(FILE).run(out)``.
"""

from __future__ import annotations

from pathlib import Path

from sightline.studies.results import StudyResults, load_results
from sightline.studies.schema import StudySpec, load_study

__all__ = ["Study", "StudyResults", "load_results"]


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
