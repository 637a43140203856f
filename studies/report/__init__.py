"""``sightline report DIR``: ``report.md`` and a self-contained ``report.html`` (PNG figures in
``DIR/figures/``, embedded as base64 in the HTML) from a finished study folder.

The report is built as data (:mod:`.document`: sections of paragraphs, tables and figures, two small
renderers) from the study's results read through one typed reader
(:class:`studies.results.StudyResults`): :mod:`.build` assembles the sections, :mod:`.tables` and
:mod:`.figures` (a registry, :data:`~.figures.FIGURES`) make their parts.
"""

from __future__ import annotations

from sightline.studies.report.build import write_report
from sightline.studies.report.figures import (
    FIGURES,
    draw_figure,
    fig_heatmap,
    fig_status_shares,
    fig_sweep_curves,
)
from sightline.studies.report.tables import (
    ci_text,
    detail_table,
    label_noise_onset,
    main_table,
    phase_table,
    status_table,
    table_one,
)
from sightline.studies.results import read_cv_tables

__all__ = [
    "FIGURES",
    "ci_text",
    "detail_table",
    "draw_figure",
    "fig_heatmap",
    "fig_status_shares",
    "fig_sweep_curves",
    "label_noise_onset",
    "main_table",
    "phase_table",
    "read_cv_tables",
    "status_table",
    "table_one",
    "write_report",
]
