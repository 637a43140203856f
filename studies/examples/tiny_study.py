# %% [markdown]
# # A tiny Sightline study from Python
#
# Does V2V give back the warning time that the corner buildings of `cross4` take away? A laptop-sized
# version of the shipped `quickstart` study (a few runs, one training epoch: a smoke run, not a result),
# built in Python, run, and its answer plotted. Open it as a notebook with jupytext
# (`jupytext --to notebook tiny_study.py`) or run it as a script: `python tiny_study.py OUT_FOLDER`.
#
# As a script, the work sits under `if __name__ == "__main__":`: the study's worker processes are
# spawned, and a spawned process imports the main script again (Python's multiprocessing rule).

# %%
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import sightline

# %% [markdown]
# The study: the same keys as a study YAML file, validated when the object is built.


# %%
def tiny_study() -> sightline.Study:
    """Two cells (V2V penetration 0 and 1) of 12 runs on cross4, with the twins for the warning time."""
    return sightline.Study(
        name="tiny_study",
        seed=3,
        networks=("cross4",),
        runs=12,
        perception="los",
        model={
            "kinds": ["lstm"],
            "train_runs": 12,
            "train_set": {"v2v.penetration": 0.5},
            "config": {"data": {"mode_onehot": True}, "model": {"hidden": 8}, "train": {"epochs": 1}},
        },
        evaluation={"twins": True, "bootstrap": 10},
        execution={"workers": 2, "chunk_runs": 4},
        sweep={"grid": {"v2v.penetration": [0.0, 1.0]}},
    )


# %% [markdown]
# Run it, then plot the answer per cell: run-level detection rate with its 95% CI, and the runs
# behind it.


# %%
def plot_answer(results: sightline.StudyResults, path: Path) -> None:
    summary = results.summary
    x = summary["v2v.penetration"]
    y = summary["detection_rate"]
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.errorbar(
        x, y, yerr=[y - summary["detection_rate_lo"], summary["detection_rate_hi"] - y], fmt="o-", capsize=3
    )
    ax.set_xlabel("V2V penetration")
    ax.set_ylabel("run-level detection rate")
    ax.set_title(f"{len(results.runs)} runs in {len(summary)} cells")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


# %%
if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("studies_out/tiny_study")
    study = tiny_study()
    print(f"{len(study.cells)} cells:", ", ".join(c.id for c in study.cells))
    results = study.run(out)
    columns = ["cell", "v2v.penetration", "detection_rate", "false_alarm_rate", "tta_mean_s"]
    print(results.summary[columns].to_string(index=False))
    plot_answer(results, out / "answer.png")
    print(f"per-run outcomes: {len(results.outcomes)} rows; figure: {out / 'answer.png'}")
