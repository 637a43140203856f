"""End-to-end studies on a tiny sweep: local pool vs Ray, kill -9 then --resume, the HTML report."""

from __future__ import annotations

import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import pytest

from sightline.core.qcar import QCAR_WIDTH_M
from sightline.studies.cli import main

pytestmark = pytest.mark.sumo

TINY = """\
# tiny test study
name: tiny
seed: 3
networks: [cross4]
runs: 12
perception: {perception}
model:
  kinds: [lstm]
  train_runs: 12
  train_set: {{v2v.penetration: 0.5}}
  config: {{model: {{hidden: 8}}, train: {{epochs: 1}}}}
evaluation: {{twins: true, bootstrap: 10}}
execution: {{workers: 2, chunk_runs: 2}}
sweep: {{grid: {{v2v.penetration: [0.0, 1.0]}}}}
"""


def _write(tmp: Path, perception: str = "los") -> Path:
    path = tmp / "tiny.yaml"
    path.write_text(TINY.format(perception=perception))
    return path


def _tables(root: Path) -> dict[str, pd.DataFrame]:
    out = {}
    for cell in sorted((root / "cells").iterdir()):
        for name in ("runs", "frames", "scores"):
            out[f"{cell.name}/{name}"] = pd.read_parquet(cell / f"{name}.parquet")
        for twin in sorted((cell / "twins").glob("*")):
            out[f"{cell.name}/{twin.name}/runs"] = pd.read_parquet(twin / "runs.parquet")
    return out


@pytest.fixture(scope="module")
def local_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny study on 2 local workers, with progress (what it printed is ``run.log`` beside it)."""
    import contextlib
    import io

    tmp = tmp_path_factory.mktemp("local")
    out = tmp / "out"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["study", "run", str(_write(tmp)), "--out", str(out)]) == 0
    (tmp / "run.log").write_text(printed.getvalue())
    (tmp / "first_manifest.json").write_bytes((out / "manifest.json").read_bytes())  # before any resume
    return out


def test_the_terminal_tells_the_story(local_run: Path) -> None:
    """Without a terminal, every phase writes timestamped lines with counts (simulation: runs and
    cells; the final fit; evaluation: cells, with what was scored); then the Answer, one table per
    comparison of answer.csv, the wall time, and the report's path last."""
    log = (local_run.parent / "run.log").read_text().splitlines()
    stamped = [line for line in log if line[:8].replace(":", "").isdigit() and line[2] == line[5] == ":"]
    text = "\n".join(log)
    for start in (
        "[simulate] 36 runs in 18 chunks on local",
        "[train] lstm",
        "[evaluate] 2 cells",
        "[report]",
    ):
        assert any(line[9:].startswith(start) for line in stamped), start
    progress = [line[9:] for line in stamped if " elapsed, ETA " in line]
    assert any(p.startswith("simulate: ") and "/36 runs (" in p and "cells " in p for p in progress)
    assert any(p.startswith("evaluate: 0/2 cells (") and "lstm scored " in p for p in progress)
    for end in ("simulate: 36/36 runs in ", "train: 1/1 models in ", "evaluate: 2/2 cells in "):
        assert any(line[9:].startswith(end) for line in stamped), end
    from sightline.studies.answer import answer_sentences, repeated_comparisons

    answer = pd.read_csv(local_run / "answer.csv")
    repeats = repeated_comparisons(answer)
    for (name, network, a, b), _ in answer.groupby(["comparison", "network", "from", "to"], sort=False):
        if (name, network, a, b) in repeats:  # the same runs on both sides: named once, not repeated
            first = repeats[(name, network, a, b)]
            assert f"{name} on {network}: the same numbers as {first[0]} on {first[1]}" in text
        else:
            assert f"{name} on {network}: {a} -> {b} (12 runs)" in text
    flat = " ".join(text.split())
    assert all(" ".join(line.split()) in flat for line in answer_sentences(answer))  # the sentences too
    assert text.index("Answer") < text.index("study finished in") < text.index("report: ")
    assert log[-1] == f"report: {local_run / 'report.html'}"


def test_layout_summary_and_report(local_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    manifest = (local_run / "manifest.json").read_text()
    assert "study_digest" in manifest and "versions" in manifest
    summary = pd.read_csv(local_run / "summary.csv")
    assert len(summary) == 2 and set(summary["v2v.penetration"]) == {0.0, 1.0}
    for col in (
        "collision_share",
        "f1",
        "f1_lo",
        "f1_hi",
        "auc",
        "tta_median_s",
        "false_alarm_rate",
        "wtl_s",
    ):
        assert col in summary.columns
    assert summary["runs"].tolist() == [12, 12]
    assert "recovered_s" in summary.columns  # the V2V cell has ego-only twins
    # los frames carry cam_status: pre-impact shares per cell sum to 1; the ego-only twin (same
    # trajectories and buildings, V2V off) sees exactly what the cooperative cell's camera sees
    cam = [c for c in summary.columns if c.startswith("cam_share_")]
    assert "cam_share_occluded_building" in cam and not any(c.startswith("lidar_share_") for c in summary)
    assert ((summary[cam].sum(axis=1) - 1).abs() < 1e-9).all()
    v2v = summary[summary["v2v.penetration"] == 1.0].iloc[0]
    for c in cam:
        assert v2v[f"ego_only_{c}"] == pytest.approx(v2v[c])
    runs = pd.read_parquet(local_run / "cells" / summary["cell"][0] / "runs.parquet")
    assert runs["run_id"].tolist() == list(range(12))
    assert list((local_run / "models").glob("lstm-*/model.pt"))
    html = (local_run / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 2 and (local_run / "report.md").is_file()
    figures = {p.name for p in (local_run / "figures").glob("*.png")}
    assert {
        "representative.png",
        "roc_pr.png",
        "operating_curve.png",
        "confusion.png",
        "reliability.png",
    } <= figures
    assert "encounters_v2v_penetration.png" in figures
    assert "answer_v2v_penetration.png" in figures  # the Answer's curve: WTL and V2V recovery vs the key
    # the answer comes first: the swept key's paired effect (cells 0 -> 1) and each cell's twins
    md = (local_run / "report.md").read_text()
    assert md.index("## Answer") < md.index("## Run level, by encounter") < md.index("## The model")
    answer_md = md[md.index("## Answer") : md.index("## Run level, by encounter")]
    assert answer_md.index("WTL and time recovered by V2V vs") < answer_md.index("\n- ")  # curves first
    assert "<h2>Answer</h2>" in html
    answer = pd.read_csv(local_run / "answer.csv")
    assert {"v2v.penetration", "buildings"} <= set(answer["comparison"])
    pooled = answer[(answer["comparison"] == "v2v.penetration") & (answer["encounter"] == "all")]
    assert len(pooled) == 6 and set(pooled["n_runs"]) == {12}
    assert "auc_runs" in set(pooled["metric"])
    assert (pooled["lo"] <= pooled["effect"]).all() and (pooled["effect"] <= pooled["hi"]).all()
    # the tidy summary agrees with summary.csv's run-level rates, computed independently
    long = pd.read_parquet(local_run / "summary_long.parquet")
    assert {"cell", "variant", "encounter", "metric", "value", "lo", "hi", "n"} <= set(long.columns)
    main_all = long[(long["variant"] == "main") & (long["encounter"] == "all")].set_index(["cell", "metric"])
    for _, row in summary.iterrows():
        for metric in ("detection_rate", "false_alarm_rate"):
            assert main_all.loc[(row["cell"], metric), "value"] == pytest.approx(row[metric])
    assert main(["report", str(local_run)]) == 0
    assert "report.html" in capsys.readouterr().out


def test_every_file_a_study_writes_is_in_the_outputs_table(local_run: Path) -> None:
    """studies.outputs.STUDY_OUTPUTS (the reference's and the report's file index) names every file and
    folder a study run writes."""
    from sightline.studies.outputs import describe_output

    written = [p.relative_to(local_run).as_posix() for p in sorted(local_run.rglob("*"))]
    assert not [p for p in written if describe_output(p) is None]
    kinds = {p.split("/")[0] for p in written}
    assert {"manifest.json", "summary.csv", "report.html", "cells", "train", "models", "figures"} <= kinds
    assert any(p.endswith(".runs.parquet") and "/chunks/" in p for p in written)
    assert any("/twins/ego_only/per_run_lstm.parquet" in p for p in written)


def test_html_report_renders_in_chromium(local_run: Path, tmp_path: Path) -> None:
    browser = next(
        (b for b in ("chromium", "chromium-browser", "google-chrome", "chrome") if shutil.which(b)), None
    )
    if browser is None:
        pytest.skip("no headless Chromium installed (manual check: open report.html, figures visible)")
    shot = tmp_path / "shot.png"
    subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'chromium-profile'}",
            f"--screenshot={shot}",
            "--window-size=1200,2000",
            (local_run / "report.html").as_uri(),
        ],
        check=True,
        timeout=60,
        capture_output=True,
    )
    import cv2

    image = cv2.imread(str(shot))
    assert image is not None and image.shape[0] >= 1000
    # the page is not blank and the embedded figures are drawn (their coloured lines and CI bands)
    assert (image.min(axis=2) < 235).mean() > 0.03
    coloured = (image.max(axis=2).astype(int) - image.min(axis=2).astype(int)) > 40
    assert coloured.mean() > 0.001


def _table_headers(md: str) -> set[str]:
    """Every header cell of every Markdown table in ``md``."""
    lines = md.splitlines()
    out: set[str] = set()
    for above, line in itertools.pairwise(lines):
        if line.startswith("|---") and above.startswith("|"):
            out |= {h.strip() for h in above.strip().strip("|").split("|")}
    return out


def test_every_metric_the_report_shows_is_defined(local_run: Path) -> None:
    """Walk every table header of the report: each is a term of the one definitions table (or a
    swept key), and the glossary section lists every term."""
    from sightline.studies.glossary import TERMS, defines

    md = (local_run / "report.md").read_text()
    headers = _table_headers(md)
    assert {"mean warning (s)", "detection (runs)", "F1 (prefix)", "WTL (s)"} <= headers
    swept = {"penetration"}
    assert sorted(h for h in headers - swept if not defines(h)) == []
    glossary = md.split("## Glossary", 1)[1]
    assert all(f"`{t.header}`" in glossary for t in TERMS)
    assert not defines("recall") and not defines("detection_rate")  # raw names are not headers


def test_html_report_fits_1400_px_in_chromium(local_run: Path, tmp_path: Path) -> None:
    """Nothing in the page is wider than a 1400 px window: a script added to a copy of the page writes
    the document's scroll width into the DOM that headless Chromium dumps after loading it."""
    browser = next((b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)
    if browser is None:
        pytest.skip("no headless Chromium installed")
    page = (local_run / "report.html").read_text()
    probe = (
        "<script>document.body.setAttribute('data-width', "
        "String(document.documentElement.scrollWidth));</script></body>"
    )
    copy = tmp_path / "probe.html"
    copy.write_text(page.replace("</body>", probe))
    dom = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--no-first-run",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--window-size=1400,900",
            "--dump-dom",
            copy.as_uri(),
        ],
        check=True,
        timeout=60,
        capture_output=True,
        text=True,
    ).stdout
    import re

    found = re.search(r'data-width="(\d+)"', dom)
    assert found is not None, dom[-500:]
    assert int(found.group(1)) <= 1400


def test_ray_equals_local(local_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("ray")
    import ray

    workers_tmp = Path(tempfile.gettempdir())  # where Ray's workers, started from here, would write
    before = set(workers_tmp.glob("sightline-state-*"))
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))  # where the executor makes its workers' folder
    out = tmp_path / "ray"
    cmd = ["study", "run", str(_write(tmp_path)), "--out", str(out), "--executor", "ray", "--workers", "2"]
    try:
        assert main([*cmd, "--no-progress"]) == 0
    finally:
        ray.shutdown()  # a no-op when the executor shut down the Ray it started
    # regression: Ray killed its workers at shutdown, before they removed their SUMO state files
    assert set(workers_tmp.glob("sightline-state-*")) - before == set()
    assert sorted(p.name for p in scratch.iterdir()) == []
    a, b = _tables(local_run), _tables(out)
    assert a.keys() == b.keys()
    for key in a:
        pd.testing.assert_frame_equal(a[key], b[key], obj=key)


def test_kill9_then_resume(local_run: Path, tmp_path: Path) -> None:
    study = _write(tmp_path)
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "sightline.studies.cli",
        "study",
        "run",
        str(study),
        "--out",
        str(out),
        "--no-progress",
    ]
    env = {**os.environ, "TMPDIR": str(tmp_path)}  # a killed study leaves its pool's scratch folder here
    proc = subprocess.Popen(
        cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env
    )
    deadline = time.time() + 120
    try:
        while time.time() < deadline:
            if len(list(out.glob("cells/*/chunks/*.runs.parquet"))) >= 3:
                break
            if proc.poll() is not None:
                pytest.fail("the study finished before it could be killed")
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert not (out / "summary.csv").exists()
    done_before = len(list(out.glob("cells/*/chunks/*.runs.parquet")))
    assert main(["study", "run", str(study), "--out", str(out), "--no-progress"]) == 2  # needs --resume
    assert main(["study", "run", str(study), "--out", str(out), "--resume", "--no-progress"]) == 0
    assert len(list(out.glob("cells/*/chunks/*.runs.parquet"))) >= done_before
    a, b = _tables(local_run), _tables(out)
    assert a.keys() == b.keys()
    for key in a:
        if key.endswith("runs"):
            assert b[key]["run_id"].tolist() == list(range(12)), key
        pd.testing.assert_frame_equal(a[key], b[key], obj=key)
    pd.testing.assert_frame_equal(pd.read_csv(local_run / "summary.csv"), pd.read_csv(out / "summary.csv"))


def test_resume_of_finished_study_is_a_no_op(local_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--resume`` of a finished study says so (exit code 0) and writes nothing: every file of the
    folder, manifest and report included, keeps its bytes and its modification time."""
    study = local_run.parent / "tiny.yaml"

    def stamps() -> dict[Path, tuple[int, bytes]]:
        files = [f for f in local_run.rglob("*") if f.is_file() and f.name != ".lock"]
        return {f: (f.stat().st_mtime_ns, f.read_bytes()) for f in files}

    stored = stamps()
    assert main(["study", "run", str(study), "--out", str(local_run), "--resume"]) == 0
    out = capsys.readouterr().out.strip()
    assert out == (
        f"study 'tiny' is already finished (report: {local_run / 'report.html'}); use --force to run it again"
    )
    assert stored and stamps() == stored


def test_resume_with_another_study_is_refused(
    local_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Pointing another study at the folder suggests commands that work: continuing the folder's own
    study (which, finished, says so), a new folder that does not exist yet, or --force."""
    import shlex

    other = tmp_path / "other.yaml"
    other.write_text(TINY.format(perception="los").replace("seed: 3", "seed: 4"))
    for resume in ([], ["--resume"]):
        assert main(["study", "run", str(other), "--out", str(local_run), *resume]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "holds a different study ('tiny' with other settings)" in err
        commands = [shlex.split(c) for c in err.split("`")[1::2]]
        assert [c[-1] for c in commands] == ["--resume", commands[1][-1], "--force"]
        theirs, new_folder, replace = commands
        assert theirs == [
            "sightline",
            "study",
            "run",
            str(local_run.parent / "tiny.yaml"),
            "--out",
            str(local_run),
            "--resume",
        ]
        assert (
            new_folder[:4] == ["sightline", "study", "run", str(other)] and not Path(new_folder[-1]).exists()
        )
        assert replace == ["sightline", "study", "run", str(other), "--out", str(local_run), "--force"]
    assert main(theirs[1:]) == 0
    assert "already finished" in capsys.readouterr().out


def test_a_refused_folder_starts_no_worker(
    local_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Regression: the output folder was checked after the workers had been started."""
    from sightline.studies import runner

    started: list[str] = []
    monkeypatch.setattr(runner, "make_executor", lambda *a: started.append("pool"))
    study = local_run.parent / "tiny.yaml"
    assert main(["study", "run", str(study), "--out", str(local_run), "--no-progress"]) == 2
    assert "already holds this study, finished" in capsys.readouterr().err
    stray = tmp_path / "stray"
    stray.mkdir()
    (stray / "notes.txt").write_text("mine")
    for force in ([], ["--force"]):
        assert main(["study", "run", str(study), "--out", str(stray), "--no-progress", *force]) == 2
        assert "not empty and holds no manifest.json (not a study folder" in capsys.readouterr().err
    assert started == []
    assert not (stray / "manifest.json").exists() and (stray / "notes.txt").read_text() == "mine"


MINI = """\
name: mini
seed: 5
networks: [cross4]
runs: 4
perception: los
model:
  kinds: [lstm]
  train_runs: 8
  config: {model: {hidden: 4}, train: {epochs: 3}}
evaluation: {twins: false, bootstrap: 0}
execution: {workers: 1, chunk_runs: 4}
"""


def test_force_runs_a_study_again_from_the_start(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One worker (folds, fits and cells run in the study's process): the fit reports each epoch.
    ``--force`` then removes the folder's study and runs it again (same summary); with ``--resume``
    it is refused."""
    path = tmp_path / "mini.yaml"
    path.write_text(MINI)
    out = tmp_path / "out"
    assert main(["study", "run", str(path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "train: 0/1 models (33%)" in printed and " - lstm epoch 1/3" in printed
    assert "train: 0/1 models (67%)" in printed and " - lstm epoch 2/3" in printed
    assert "Answer: no comparisons" in printed
    summary = (out / "summary.csv").read_text()
    (out / "old.txt").write_text("from before")
    (out / "summary.csv").write_text("stale")
    assert main(["study", "run", str(path), "--out", str(out), "--resume", "--force"]) == 2
    assert "--force and --resume: choose one" in capsys.readouterr().err
    assert main(["study", "run", str(path), "--out", str(out), "--force", "--no-progress"]) == 0
    assert not (out / "old.txt").exists() and (out / "summary.csv").read_text() == summary


ORACLE = """\
name: oracle
seed: 4
networks: [cross4]
runs: 8
perception: pipeline
model:
  kinds: [lstm, ttc]
  train_runs: 24
  cv_folds: 2
  oracle: true
  intent: true
  config: {model: {hidden: 8}, train: {epochs: 1, val_share: 0}, eval: {folds: 2, operating_point: fixed}}
evaluation: {twins: false, bootstrap: 0}
execution: {workers: 1, chunk_runs: 8}
"""


def test_table_i_puts_each_model_beside_its_oracle(tmp_path: Path) -> None:
    """``model.oracle``: every kind is also cross-validated on the ground-truth features, and with
    ``model.intent`` with the V2V intent channels; Table I (``table_i.csv`` and the report) has a
    perceived, an oracle and an intent row per kind, and each model really reads what its row says
    (its config)."""
    import json

    path = tmp_path / "oracle.yaml"
    path.write_text(ORACLE)
    out = tmp_path / "out"
    assert main(["study", "run", str(path), "--out", str(out), "--no-progress"]) == 0
    table = pd.read_csv(out / "table_i.csv")
    assert sorted(zip(table["model"], table["features"], strict=True)) == [
        ("lstm", "ground truth (oracle)"),
        ("lstm", "perceived"),
        ("lstm", "perceived + V2V intent"),
        ("ttc", "ground truth (oracle)"),
        ("ttc", "perceived"),
        ("ttc", "perceived + V2V intent"),
    ]
    assert {"Precision", "F1-Score", "AUC", "False-alarm rate"} <= set(table.columns)
    for folder in (out / "models").iterdir():
        cfg = json.loads((folder / "config.json").read_text())
        assert cfg["data"]["features"] == ("gt" if "-oracle-" in folder.name else "fused")
        assert cfg["data"]["v2v_ttc"] == ("-intent-" in folder.name)
        assert cfg["data"]["ego_speed"] == (folder.name.startswith("ttc"))
    assert "k-fold validation (Table I)" in (out / "report.md").read_text()
    warning = pd.read_csv(out / "table_warning.csv")
    assert {"Brier score", "ECE", "AP (runs)", "TTA @ 80% recall (s)", "Detection @ FA target"} <= set(
        warning.columns
    )
    assert (out / "figures" / "calibration.png").is_file()
    for folder in (out / "models").iterdir():
        rel = pd.read_csv(folder / "cv_reliability.csv")
        assert len(rel) == 10 and rel["n"].sum() > 0
        assert len(pd.read_csv(folder / "cv_tta_fa.csv")) == 49


HELD_OUT = """\
name: held_out
seed: 5
networks: [cross4]
runs: 8
perception: los
model:
  kinds: [lstm]
  train_runs: 16
  config:
    model: {hidden: 8}
    train: {epochs: 2, val_share: 0.5}
    eval: {operating_point: held_out, target_false_alarm: 0.5}
evaluation: {twins: false, bootstrap: 0}
execution: {workers: 1, chunk_runs: 8}
"""


def test_a_study_decides_at_the_threshold_its_model_chose(tmp_path: Path) -> None:
    """``eval.operating_point: held_out``: the model folder records the threshold chosen on its held-out
    training runs, and the cell's run-level decisions (``per_run_lstm.parquet``, what the Answer
    compares) are its streamed scores against that threshold, not the fixed 0.5."""
    import json

    path = tmp_path / "held_out.yaml"
    path.write_text(HELD_OUT)
    out = tmp_path / "out"
    assert main(["study", "run", str(path), "--out", str(out), "--no-progress"]) == 0
    (folder,) = (out / "models").iterdir()
    fit = json.loads((folder / "meta.json").read_text())["fit_info"]
    thr = fit["operating_threshold"]
    assert fit["operating_runs"] == 8 and thr != 0.5
    (cell,) = (out / "cells").iterdir()
    per_run = pd.read_parquet(cell / "per_run_lstm.parquet").set_index("run_id")
    scores = pd.read_parquet(cell / "scores.parquet").merge(
        pd.read_parquet(cell / "runs.parquet")[["run_id", "collision_frame"]]
    )
    scores = scores[
        (scores["step"] >= 2)
        & ((scores["collision_frame"] < 0) | (scores["frame"] <= scores["collision_frame"]))
    ]
    peak = scores.groupby("run_id")["probability"].max().reindex(per_run.index)
    assert per_run["alarm"].tolist() == (peak >= thr).tolist()
    assert (peak >= thr).tolist() != (peak >= 0.5).tolist()  # the fixed threshold decides otherwise
    assert fit["operating_rule"] == "false_alarm" and fit["operating_source"] == "held_out"
    # the report's operating curve marks the point in use: the per-run table's rates at the threshold,
    # false alarms on safe runs only, which the curve recomputed from the scores passes through
    from sightline.studies.report.figures import operating_points
    from sightline.studies.results import load_results

    assert (out / "figures" / "operating_curve.png").is_file()
    ((_, curve, point),) = operating_points(load_results(out), "lstm")
    kind = pd.read_parquet(cell / "runs.parquet").set_index("run_id")["kind"].reindex(per_run.index)
    warned, col = per_run["alarm"].astype(bool), per_run["collision"].astype(bool)
    safe = kind.eq("safe") & ~col
    assert point["threshold"] == thr
    assert point["detection_rate"] == warned[col].mean()
    assert point["safe_false_alarm_rate"] == warned[safe].mean()
    assert point["tta_mean_s"] == pytest.approx(per_run.loc[col, "tta_s"].fillna(0.0).mean())
    at = curve[curve["threshold"] == thr].iloc[0]
    for key in ("detection_rate", "safe_false_alarm_rate", "tta_mean_s"):
        assert at[key] == pytest.approx(point[key], nan_ok=True), key


PROTOCOLS = """\
name: protocols
seed: 4
networks: [cross4]
runs: 8
perception: pipeline
scenario: {collision_share: 0.4, near_miss_mechanism: reactive}
sweep:
  zip:
    scenario.near_miss_share: [0.0, 0.25]
model:
  kinds: [lstm]
  retrain: per_cell
  train_runs: 16
  cv_folds: 2
  oracle: true
  config: {model: {hidden: 8}, train: {epochs: 1, val_share: 0}, eval: {folds: 2, operating_point: fixed}}
evaluation: {twins: false, bootstrap: 0}
execution: {workers: 1, chunk_runs: 8}
"""


def test_table_i_names_the_training_set_of_each_protocol(tmp_path: Path) -> None:
    """Regression: with ``retrain: per_cell`` (paper_replication's two protocols) Table I had two
    indistinguishable ``lstm`` rows per feature set; each row now says which cell's training set
    it was cross-validated on, and that set's runs are the ones its cell asked for."""
    import json

    path = tmp_path / "protocols.yaml"
    path.write_text(PROTOCOLS)
    out = tmp_path / "out"
    assert main(["study", "run", str(path), "--out", str(out), "--no-progress"]) == 0
    table = pd.read_csv(out / "table_i.csv")
    cells = [c["id"] for c in json.loads((out / "manifest.json").read_text())["cells"]]
    assert len(cells) == 2
    assert sorted(zip(table["trained on"], table["features"], strict=True)) == sorted(
        (cell, features) for cell in cells for features in ("ground truth (oracle)", "perceived")
    )
    assert list(table.columns[:3]) == ["trained on", "model", "features"]
    report = (out / "report.md").read_text()
    assert all(f"lstm, ground truth (oracle), {cell}" in report for cell in cells)
    planned = {
        cell: set(pd.read_parquet(out / "train" / f"train_{cell}" / "runs.parquet")["planned_kind"])
        for cell in cells
    }
    assert "near_miss" not in planned[cells[0]] and "near_miss" in planned[cells[1]]


def test_the_phase_times_add_up_to_the_wall_time_printed(local_run: Path, tmp_path: Path) -> None:
    """Regression: the report's time table summed to less than the wall time ``study run`` printed
    (its own writing and the start-up were left out). Now its rows ("other" included) add up to its
    total, which is the wall time printed and the manifest's; rendered again from the manifest, the
    table is the same."""
    import re
    import shutil

    from sightline.studies.report import write_report

    log = (local_run.parent / "run.log").read_text()
    printed = re.search(r"study finished in ([0-9.]+) s", log)
    assert printed is not None

    def table(root: Path) -> dict[str, float]:
        md = (root / "report.md").read_text().split("## Where the time went")[1].split("\n## ")[0]
        rows = [
            line.split("|")[1:3] for line in md.splitlines() if line.startswith("| ") and "phase" not in line
        ]
        return {name.strip(): float(wall) for name, wall in rows}

    times = table(local_run)
    assert {"simulate", "train", "evaluate", "report", "other", "total"} <= set(times)
    parts = [v for k, v in times.items() if k != "total"]
    assert abs(sum(parts) - times["total"]) <= 0.05 * len(parts)  # each row rounded to 0.1 s
    assert f"{times['total']:.1f}" == printed.group(1)
    manifest = json.loads((local_run / "manifest.json").read_text())
    assert f"{manifest['wall_s_last_session']:.1f}" == printed.group(1)
    copy = tmp_path / "copy"
    shutil.copytree(local_run, copy)
    write_report(copy)
    assert table(copy) == times


def test_manifest_and_report_say_where_the_time_went(local_run: Path) -> None:
    import json

    from sightline.studies.phases import PHASES

    # local_run may have been resumed by other tests: its last session has at least these phases
    phases = json.loads((local_run / "manifest.json").read_text())["phases_last_session"]
    assert {"simulate", "report"} <= set(phases) <= set(PHASES)
    assert all(v["wall_s"] >= 0 and v["cpu_s"] >= 0 for v in phases.values())
    assert "Where the time went" in (local_run / "report.md").read_text()
    # each twin is a run of its own (sensed, written), its SUMO drive the main run's
    first = json.loads((local_run.parent / "first_manifest.json").read_text())["phases_last_session"]
    written = sum(len(pd.read_parquet(p)) for p in local_run.glob("**/runs.parquet"))
    drives = sum(len(pd.read_parquet(p)) for p in (local_run / "train").glob("*/runs.parquet"))
    drives += sum(len(pd.read_parquet(p)) for p in (local_run / "cells").glob("*/runs.parquet"))
    assert (first["simulate"]["count"], first["simulate"]["drives"]) == (written, drives) == (72, 36)


class _FakeClocks:
    """Wall and CPU clocks that move only when a test says so (``PhaseClock`` reads them through
    ``studies.phases.time.perf_counter`` and ``studies.phases.cpu_seconds``)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        import types

        from sightline.studies import phases

        self.wall_s = 100.0
        self.cpu_s = 10.0
        monkeypatch.setattr(phases, "time", types.SimpleNamespace(perf_counter=lambda: self.wall_s))
        monkeypatch.setattr(phases, "cpu_seconds", lambda: self.cpu_s)

    def advance(self, wall_s: float, cpu_s: float) -> None:
        self.wall_s += wall_s
        self.cpu_s += cpu_s


def test_phase_clock_times_nested_phases_exclusively(monkeypatch: pytest.MonkeyPatch) -> None:
    from sightline.studies.phases import PhaseClock

    clocks = _FakeClocks(monkeypatch)
    clock = PhaseClock()
    with clock.phase("evaluate"):
        clocks.advance(0.25, 0.125)
        with clock.phase("score"):
            clocks.advance(0.5, 0.375)
        clocks.advance(0.125, 0.25)
    d = clock.as_dict()
    assert list(d) == ["score", "evaluate"]  # PHASES order
    assert d["score"] == {"wall_s": 0.5, "cpu_s": 0.375}
    # the inner phase's seconds are not counted twice: the outer one keeps only its own
    assert d["evaluate"] == {"wall_s": 0.375, "cpu_s": 0.375}
    with pytest.raises(ValueError, match="unknown phase"), clock.phase("nap"):
        pass


def test_a_snapshot_counts_open_phases_and_the_report_sees_it_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """While the report phase (inside nothing) and a nested score phase are open, a snapshot gives each
    its exclusive seconds so far, and the wall since the session started; the report's time table
    (:func:`studies.report.phase_table`) reads the running session's first snapshot, every time."""
    from sightline.studies.phases import PhaseClock, live_session, live_times
    from sightline.studies.report import phase_table

    clocks = _FakeClocks(monkeypatch)
    clock = PhaseClock(started=clocks.wall_s - 2.0)  # 2 s of start-up before the clock was built
    with clock.phase("simulate"):
        clocks.advance(3.0, 1.0)
    with clock.phase("report"):
        clocks.advance(1.0, 0.5)
        with clock.phase("score"):
            clocks.advance(0.5, 0.25)
            snap = clock.snapshot({"report": 4.0})
            assert snap == {
                "phases_last_session": {
                    "simulate": {"wall_s": 3.0, "cpu_s": 1.0},
                    "score": {"wall_s": 0.5, "cpu_s": 0.25},
                    "report": {"wall_s": 1.0, "cpu_s": 4.5},
                },
                "wall_s_last_session": 6.5,
            }
            manifest = {"session_id": "s1", "phases_last_session": {}, "wall_s_last_session": 0.0}
            with live_session("s1", clock.snapshot) as shown:
                assert shown() is None
                first = phase_table(manifest)
                clocks.advance(7.0, 0.0)
                assert phase_table(manifest).equals(first) and shown() == live_times("s1")
            assert live_times("s1") is None
    walls = dict(zip(first["phase"], first["wall_s"], strict=True))
    assert walls == {"simulate": 3.0, "score": 0.5, "report": 1.0, "other": 2.0, "total": 6.5}


def test_training_tasks_give_the_same_bytes_for_any_worker_count(tmp_path: Path) -> None:
    """Folds, kinds and oracles train, and cells are scored and evaluated, as tasks on the executor
    (chunks written by the workers): --workers 1 and --workers 2 give the same summary.csv, Table I,
    k-fold files, chunk files and scores, byte for byte."""
    tiny = TINY.format(perception="los")
    text = tiny.replace("  kinds: [lstm]\n", "  kinds: [lstm, ttc]\n  cv_folds: 2\n  oracle: true\n").replace(
        "train: {epochs: 1}}", "train: {epochs: 1, val_share: 0}, eval: {operating_point: fixed}}"
    )
    assert text != tiny
    study = tmp_path / "cv.yaml"
    study.write_text(text.replace("name: tiny", "name: tiny_cv"))
    outs = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        assert (
            main(["study", "run", str(study), "--out", str(out), "--workers", str(workers), "--no-progress"])
            == 0
        )
        outs[workers] = out
    kfold = sorted(str(p.relative_to(outs[1])) for p in (outs[1] / "models").glob("*/cv_*.csv"))
    chunks = sorted(str(p.relative_to(outs[1])) for p in outs[1].rglob("chunks/*.parquet"))
    scores = sorted(str(p.relative_to(outs[1])) for p in outs[1].rglob("scores.parquet"))
    names = ["summary.csv", "table_i.csv", *kfold, *chunks, *scores]
    assert len(kfold) > 4 and len(chunks) > 4 and scores
    for name in names:
        assert (outs[1] / name).read_bytes() == (outs[2] / name).read_bytes(), name
    phases = json.loads((outs[2] / "manifest.json").read_text())["phases_last_session"]
    assert set(phases) == {
        "simulate",
        "consolidate",
        "cross-validate",
        "train",
        "score",
        "evaluate",
        "report",
    }
    # the workers' CPU is counted: the parent alone spends well under a second in this phase, the
    # workers about 4 s simulating (CPU time, so a loaded machine does not move it the way it moves wall)
    assert phases["simulate"]["cpu_s"] > 2.0
    assert phases["cross-validate"]["cpu_s"] > 0


def test_phase_clock_shares_a_batch_among_the_phases_its_tasks_timed(monkeypatch: pytest.MonkeyPatch) -> None:
    """A batch of self-timed tasks: the batch's wall is split in proportion to the tasks' own phase
    walls; CPU of a task run elsewhere is added, CPU of a task run here is moved out of the batch."""
    import os

    from sightline.studies.phases import PhaseClock

    clocks = _FakeClocks(monkeypatch)
    clock = PhaseClock()
    elsewhere = {"evaluate": [1.0, 1.0], "score": [3.0, 2.5]}
    here = {"evaluate": [0.0, 0.0], "consolidate": [0.0, 0.1]}
    with clock.batch("evaluate") as parts:
        clocks.advance(0.5, 0.25)  # the batch's wall, and this process's CPU (the local task's 0.1 too)
        parts += [(elsewhere, os.getpid() + 1), (here, os.getpid())]
    d = clock.totals
    assert d["evaluate"][0] + d["score"][0] + d.get("consolidate", [0.0])[0] == pytest.approx(0.5)
    assert d["score"][0] == pytest.approx(0.75 * 0.5)
    assert d["evaluate"][0] == pytest.approx(0.25 * 0.5)
    assert d["score"][1] == pytest.approx(2.5)
    assert d["consolidate"] == pytest.approx([0.0, 0.1])
    # the batch's own CPU 0.25 plus the remote task's 1.0, less the local 0.1 moved out
    assert d["evaluate"][1] == pytest.approx(0.25 + 1.0 - 0.1)


def test_the_manifest_says_what_each_phase_did_per_second_and_where_its_cpu_went(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Counted work becomes runs per wall second and CPU ms per run; the tasks' CPU by part becomes
    shares of the phase's CPU, the rest ``other``; the report's time table shows both."""
    from sightline.studies.phases import PhaseClock
    from sightline.studies.report import phase_table

    clocks = _FakeClocks(monkeypatch)
    clock = PhaseClock()
    with clock.phase("simulate"):
        clocks.advance(4.0, 1.0)
    clock.add_cpu("simulate", 7.0)  # the workers' CPU
    clock.add_work("simulate", 40, "runs", {"sumo": 2.0, "sensing": 4.0}, drives=20)
    clock.add_work("simulate", 10, "runs", {"sensing": 1.0, "writing": 0.5}, drives=5)
    with clock.phase("train"):
        clocks.advance(2.0, 2.0)
    clock.add_work("train", 3, "models")
    d = clock.as_dict()
    assert d["simulate"] == {
        "wall_s": 4.0,
        "cpu_s": 8.0,
        "unit": "runs",
        "count": 50,
        "per_s": 12.5,
        "cpu_ms_per": 160.0,
        "drives": 25,
        "cpu_shares": {"sumo": 0.25, "sensing": 0.625, "writing": 0.0625, "other": 0.0625},
    }
    assert d["train"]["per_s"] == 1.5 and "cpu_shares" not in d["train"]
    table = phase_table({"phases_last_session": d}).set_index("phase")
    assert table.loc["simulate", "per_s"] == "12.50 runs/s (160.0 ms CPU each, 25 SUMO drives)"
    assert table.loc["simulate", "cpu_by_part"] == "sumo 25%, sensing 62%, writing 6%, other 6%"
    assert table.loc["total", "per_s"] == ""


def test_local_workers_start_with_the_pairs_the_parent_derived() -> None:
    """``check_cell_networks`` derives each network's path pairs in the parent; the local workers take
    them as they start (the pool's initializer), so none derives them again."""
    from sightline.cosim.networks import load_network, resolve_network
    from sightline.cosim.runner import derived_pairs, network_pairs
    from sightline.studies.executors import LocalExecutor

    network_pairs(load_network(resolve_network("tjunction")), QCAR_WIDTH_M)
    pairs = derived_pairs()
    pool = LocalExecutor(2)
    try:
        pool.warm(pairs)
        seen = pool.run_calls(derived_pairs, [(), ()])
    finally:
        pool.close()
    assert all(set(s) == set(pairs) for s in seen)
    key = next(k for k in pairs if "tjunction" in k[0])
    assert all([p.id for p in s[key]] == [p.id for p in pairs[key]] for s in seen)


def test_local_workers_leave_no_sumo_state_file_behind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A local worker leaves through ``os._exit`` (skipping the interpreter's teardown), and a killed
    one cannot clean up at all: the workers keep their SUMO state files in the pool's scratch folder,
    which is gone once the pool is closed."""
    from sightline.studies.executors import LocalExecutor, SimTask
    from sightline.studies.schema import CellConfig

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where the pool makes its scratch folder
    pool = LocalExecutor(2)
    try:
        pool.warm({})
        tasks = [SimTask("t", k, "tjunction", {"main": CellConfig()}, 1, (k,), "los") for k in range(4)]
        results = [result for _, result in pool.map(tasks)]
        seen = sorted(p.name for p in tmp_path.glob("sightline-pool-*/sightline-state-*"))
    finally:
        pool.close()
    assert len(results) == 4 and all(r["main"].run_rows()[0]["status"] == "ok" for r in results)
    assert seen, "the workers held no SUMO session: the test tests nothing"
    assert sorted(tmp_path.glob("sightline-*")) == []


def test_figures_drawn_on_the_pool_equal_those_drawn_here(local_run: Path, tmp_path: Path) -> None:
    """``study run`` draws the report's figures as tasks on its pool (2 workers here); drawn again in
    this process, every figure and report.md (up to its phase table) are the same bytes."""
    import shutil

    from sightline.studies.report import draw_figure, write_report

    copy = tmp_path / "copy"
    shutil.copytree(local_run, copy)
    shutil.rmtree(copy / "figures")
    write_report(copy)
    pngs = sorted(p.name for p in (local_run / "figures").glob("*.png"))
    assert pngs and pngs == sorted(p.name for p in (copy / "figures").glob("*.png"))
    for name in pngs:
        assert (copy / "figures" / name).read_bytes() == (local_run / "figures" / name).read_bytes(), name

    def text(root: Path) -> str:  # the phase table: test_the_phase_times_add_up_to_the_wall_time_printed
        return (root / "report.md").read_text().split("## Where the time went")[0]

    assert text(copy) == text(local_run) and "## Run level, by encounter" in text(copy)
    with pytest.raises(ValueError, match="not a report figure"):
        draw_figure("write_report", (copy,))


def test_the_quick_exit_is_for_pool_workers_only() -> None:
    """``_warm`` registers the ``os._exit(0)`` at exit only in a pool's worker: in a main program it
    would turn every exit status (pytest's included) into 0."""
    import subprocess
    import sys

    code = "import pickle, sys, sightline.studies.executors as e; e._warm(pickle.dumps({})); sys.exit(3)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 3


def test_matched_comparisons_hold_every_side_at_the_safe_false_alarm_target(local_run: Path) -> None:
    """``evaluation.matched_false_alarm``: every side (cell and twin) at its own post-hoc threshold, the
    lowest at which at most the target share of its safe runs warn (one run fewer than that share would
    be exceeded just below it); the same pairs as the study's comparisons, named as matched."""
    import numpy as np

    from sightline.studies.answer import MATCHED_SUFFIX, matched_comparisons, study_comparisons
    from sightline.studies.results import load_results

    results = load_results(local_run)
    target = 0.25
    matched = matched_comparisons(results, "lstm", target)
    plain = study_comparisons(results, "lstm")
    suffix = MATCHED_SUFFIX.format(target=target)
    assert [(c.name, c.network) for c in matched] == [(c.name + suffix, c.network) for c in plain]
    assert any(c.name.startswith("v2v,") for c in matched)  # the recovered warning time, matched too
    for c in matched:
        for side in (c.a, c.b):
            o = side.runs
            thr = float(o["threshold"].iloc[0])
            assert (o["alarm"] == (o["score"] >= thr)).all()
            safe = o[~o["collision"] & ~o["near_miss"]]
            assert (safe["score"] >= thr).mean() <= target
            below = (safe["score"] >= np.nextafter(thr, -np.inf)).sum()
            assert below > int(np.floor(target * len(safe) + 1e-9))


def test_model_folder_keys_of_default_configs_stay_as_they_were(tmp_path: Path) -> None:
    """The eval keys of the operating rule enter a model folder's key only when set: a default config's
    key is the hash of its JSON without them (the key cached models had before they existed), and
    choosing another rule gives another folder."""
    import hashlib

    from sightline.models.config import build_config
    from sightline.studies.runner import LATER_TRAIN_KEYS, OPERATING_KEYS, _model_folder
    from sightline.studies.storage import StudyDir

    store = StudyDir(tmp_path)
    cfg = build_config({"model": {"name": "lstm"}})
    text = cfg.model_dump_json()
    for part, keys in ((cfg.eval, OPERATING_KEYS), (cfg.train, LATER_TRAIN_KEYS)):
        for key in keys:
            value = part.model_dump_json(include={key})[1:-1]  # '"operating_rule":"false_alarm"'
            text = text.replace("," + value, "")
    expected = hashlib.sha256(("fp" + text).encode()).hexdigest()[:16]
    assert "operating_rule" not in text and "batching" not in text
    assert _model_folder(store, "lstm", "perceived", "fp", cfg).name == f"lstm-{expected}"
    other = build_config({"model": {"name": "lstm"}, "eval": {"operating_rule": "max_f1"}})
    assert _model_folder(store, "lstm", "perceived", "fp", other) != _model_folder(
        store, "lstm", "perceived", "fp", cfg
    )
    by_length = build_config({"model": {"name": "lstm"}, "train": {"batching": "length"}})
    assert _model_folder(store, "lstm", "perceived", "fp", by_length) != _model_folder(
        store, "lstm", "perceived", "fp", cfg
    )
