"""The public Python API: README's worked example and the example notebook run for real, and a study is
validated once per process (the parent builds every config; nothing is validated again while it runs,
and no worker validates a study, cell or simulate config)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from collections import Counter
from pathlib import Path

import pytest

pytestmark = [pytest.mark.sumo, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]

COUNTING = '''\
"""Counts every pydantic validation of the study's config classes, in every process (appended to a log:
pool workers leave with os._exit, so nothing may wait for exit)."""
import os

LOG = os.environ["SIGHTLINE_VALIDATION_LOG"]
PHASE = ["build"]


class _Counting:
    def __init__(self, inner, name):
        self._inner, self._name = inner, name

    def __getattr__(self, attr):
        fn = getattr(self._inner, attr)
        if not attr.startswith("validate_"):
            return fn

        def wrapped(*args, **kwargs):
            with open(LOG, "a") as log:
                log.write(f"{os.getpid()} {self._name} {PHASE[0]}\\n")
            return fn(*args, **kwargs)

        return wrapped


from sightline.cosim.config import SimulateConfig
from sightline.models.config import TrainConfig
from sightline.studies import api, schema

for cls in (schema.StudySpec, api.Study, schema.CellConfig, SimulateConfig, TrainConfig):
    cls.__pydantic_validator__ = _Counting(cls.__pydantic_validator__, cls.__name__)
_run = api.Study.run


def run(self, *args, **kwargs):
    PHASE[0] = "run"
    try:
        return _run(self, *args, **kwargs)
    finally:
        PHASE[0] = "after"


api.Study.run = run
'''

CHECKS = """
import os
import pandas as pd
from sightline.studies.api import StudyResults

assert isinstance(results, StudyResults) and len(results.summary) == 2
assert set(results.runs["cell"]) == {c.id for c in tiny.cells} and len(results.runs) == 2 * tiny.runs
assert {"model", "cell"} <= set(results.outcomes.columns) and len(results.outcomes) == 2 * tiny.runs
assert len(results.frames) > 0 and isinstance(results.manifest, dict)
assert isinstance(sim.runs, pd.DataFrame) and len(sim.runs) == 4 and sim.meta.frame_dt_s > 0
expected = sum(
    (1 + sum(len(c.variants) for c in s.cells)) * (2 if s.base.model.train_set else 1) for s in (study, tiny)
)
print("PARENT", os.getpid(), "EXPECTED_CELL_CONFIGS", expected)
"""


def readme_example() -> str:
    """The first ``python`` block under README's "Python API" heading."""
    text = (REPO / "README.md").read_text()
    section = text.split("### Python API", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match, "README: no python block under 'Python API'"
    return match.group(1)


def test_readme_example_runs_and_validates_each_config_once(tmp_path: Path) -> None:
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(COUNTING)
    log = tmp_path / "validations.log"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(site), *filter(None, [os.environ.get("PYTHONPATH")])]),
        "SIGHTLINE_VALIDATION_LOG": str(log),
    }
    code = readme_example() + textwrap.dedent(CHECKS)
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "studies_out" / "tiny" / "report.html").is_file()
    parent, expected = re.search(r"PARENT (\d+) EXPECTED_CELL_CONFIGS (\d+)", proc.stdout).groups()  # type: ignore[union-attr]
    events = [line.split() for line in log.read_text().splitlines()]
    mine = Counter((name, phase) for pid, name, phase in events if pid == parent)
    workers = Counter(name for pid, name, _ in events if pid != parent)
    assert mine[("Study", "build")] == 2, mine  # Study.load("quickstart") and Study(...): once each
    assert mine[("StudySpec", "build")] == 0, mine
    assert mine[("CellConfig", "build")] == int(expected), mine  # base, cells, twins (and training) once
    assert not [k for k in mine if k[1] == "run"], f"validated again while running: {mine}"
    assert not {"Study", "StudySpec", "CellConfig", "SimulateConfig"} & set(workers), workers
    # a worker validates only the TrainConfig of a model folder it reads from disk (config.json)
    assert set(workers) <= {"TrainConfig"}, workers


def test_example_notebook_runs_and_plots_its_answer(tmp_path: Path) -> None:
    script = REPO / "studies" / "examples" / "tiny_study.py"
    out = tmp_path / "tiny"
    proc = subprocess.run(
        [sys.executable, str(script), str(out)], cwd=tmp_path, capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (out / "answer.png").stat().st_size > 1000
    assert "detection_rate" in proc.stdout and "per-run outcomes: 24 rows" in proc.stdout


def test_study_copy_is_validated_again() -> None:
    """``model_copy`` would keep the cells of the original: a changed study is built anew."""
    import sightline

    study = sightline.Study.load("quickstart")
    changed = study.model_copy(update={"runs": 5})
    assert changed.runs == 5 and type(changed) is type(study)
    assert changed.cells[0].config == study.cells[0].config
    with pytest.raises(Exception, match="runs"):
        study.model_copy(update={"runs": 0})
