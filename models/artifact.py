"""Model folders: train (optionally cross-validated), save and load a :class:`models.training.TrainedModel`.

A folder holds ``model.pt`` (state_dict), ``config.json`` (the :class:`models.config.TrainConfig`),
``normalization.json`` (per-channel mean/std), ``meta.json`` (training-data fingerprint, versions of
torch/SUMO, fit details, loss history) and ``metrics.json`` (cross-validation results, may be ``{}``);
with cross-validation also :data:`CV_FILES` (:func:`save_model_folder`).

:func:`train_validated` then :func:`save_model_folder` is the one train -> cross-validate -> save flow
(``sightline train`` and the study's model cache both use it).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from sightline.core.config import read_json
from sightline.core.outputs import folder_mode
from sightline.core.writing import atomic_path, atomic_write_text
from sightline.models.config import TrainConfig, validate_config
from sightline.models.dataset import Normalizer, channel_names, n_channels
from sightline.models.errors import ArtifactError, ModelsError
from sightline.models.evaluation import CVResult, cross_validate, fit_final
from sightline.models.nets import build_net
from sightline.models.tables import DataFolder
from sightline.models.training import TrainedModel

if TYPE_CHECKING:
    import pandas as pd

FORMAT = 1
FILES = ("model.pt", "config.json", "normalization.json", "meta.json", "metrics.json")
"""What :func:`save_model` writes."""
CV_FILES = (
    "cv_table.csv",
    "cv_folds.csv",
    "cv_per_run.csv",
    "cv.json",
    "cv_reliability.csv",
    "cv_tta_fa.csv",
)
"""What :func:`save_model_folder` adds with a cross-validation: the Table I layout, one row per fold,
the run-level rows of every fold, and :meth:`CVResult.to_json`."""


def _json_default(value: Any) -> Any:
    if hasattr(value, "item"):
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _dump(path: Path, data: Any) -> None:
    atomic_write_text(path, json.dumps(data, indent=2, default=_json_default, allow_nan=True) + "\n")


def _csv(path: Path, table: pd.DataFrame) -> None:
    with atomic_path(path) as tmp:
        table.to_csv(tmp, index=False)


def save_model(model: TrainedModel, folder: str | Path) -> Path:
    """Write ``model`` to ``folder`` (created if needed); returns the folder path."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "model.pt") as tmp:
        torch.save(model.net.state_dict(), tmp)
    _dump(out / "config.json", model.config.model_dump(mode="json"))
    _dump(
        out / "normalization.json",
        {"channels": channel_names(model.config.data), **model.normalizer.to_json()},
    )
    meta = {
        "format": FORMAT,
        "model": model.config.model.name,
        "fingerprint": model.fingerprint,
        "versions": model.versions,
        "fit_info": model.fit_info,
        "history": model.history,
    }
    _dump(out / "meta.json", meta)
    _dump(out / "metrics.json", model.metrics)
    return out


def train_validated(
    data: DataFolder,
    config: TrainConfig,
    folds: int | None = None,
    progress: Callable[[str], None] | None = None,
    phase: Callable[[str], AbstractContextManager[object]] | None = None,
) -> tuple[TrainedModel, CVResult | None]:
    """Cross-validate ``config`` with ``folds`` folds (none when ``folds`` is None; the model keeps
    ``config`` itself, ``eval.folds`` included), then train the final model on all of ``data``.

    The final model's ``metrics`` are the cross-validation's :meth:`CVResult.to_json` (``{}`` without).
    Every fit seeds itself (:func:`models.training.seeded`), so the final model does not depend on
    whether or how the cross-validation ran. ``progress`` gets one line per fold; ``phase`` (a
    context-manager factory, e.g. a study's phase clock) wraps the ``"cv"`` and the ``"final"`` step.
    """
    if config.eval.operating_point == "cv" and folds is None:
        raise ModelsError(
            "eval.operating_point: cv chooses the threshold on the cross-validation's test folds; "
            "give the number of folds (--folds)"
        )
    step = phase or (lambda _name: contextlib.nullcontext())
    cv = None
    if folds is not None:
        cv_config = config.model_copy(update={"eval": config.eval.model_copy(update={"folds": folds})})
        with step("cv"):
            cv = cross_validate(data, config=cv_config, progress=progress)
    with step("final"):
        model = fit_final(data, config, cv_per_run=None if cv is None else cv.per_run)
    if cv is not None:
        model.metrics = cv.to_json()
    return model, cv


def _replaceable(out: Path) -> None:
    """Refuse (:class:`ArtifactError`) to replace ``out`` unless it is absent or a model folder: a folder
    holding nothing but plain model-folder files (anything else is not ours to delete)."""
    if out.is_dir():
        ours = (*FILES, *CV_FILES)
        others = sorted(
            p.name for p in out.iterdir() if p.name not in ours or (p.is_dir() and not p.is_symlink())
        )
        if others:
            raise ArtifactError(f"{out}: holds {', '.join(others[:3])}, not only a model folder's files")
    elif os.path.lexists(out):
        raise ArtifactError(f"{out}: exists and is not a folder")


def save_model_folder(model: TrainedModel, cv: CVResult | None, folder: str | Path) -> Path:
    """Write the model folder of :func:`train_validated`'s result: :func:`save_model`'s files plus, with
    ``cv``, :data:`CV_FILES`. Atomic: everything is written to a fresh private folder beside ``folder``
    (:func:`tempfile.mkdtemp`, a unique hidden name), which then takes the place of ``folder``, so
    ``folder`` is never a half-written model. An existing ``folder`` is replaced only when it holds
    nothing but model-folder files (else :class:`ArtifactError`: it is not ours to delete); it is moved
    into another fresh folder first and removed with it. Only the folders this call created are ever
    removed: whatever else lies beside ``folder`` (a ``FOLDER.partial`` of the user's, a symlink) is
    left alone. Returns the folder path.
    """
    out = Path(folder)
    _replaceable(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    aside: Path | None = None
    try:
        save_model(model, staging)
        if cv is not None:
            _csv(staging / "cv_table.csv", cv.table)
            _csv(staging / "cv_folds.csv", cv.folds)
            _csv(staging / "cv_per_run.csv", cv.per_run)
            _dump(staging / "cv.json", cv.to_json())
            if cv.reliability is not None:
                _csv(staging / "cv_reliability.csv", cv.reliability)
            if cv.tta_fa is not None:
                _csv(staging / "cv_tta_fa.csv", cv.tta_fa)
        staging.chmod(folder_mode())
        if os.path.lexists(out):
            _replaceable(out)
            aside = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".replaced", dir=out.parent))
            out.replace(aside / out.name)
        try:
            staging.replace(out)
        except OSError:
            if aside is not None:
                (aside / out.name).replace(out)
            raise
    finally:
        for ours in (staging, aside):
            if ours is not None and ours.is_dir() and not ours.is_symlink():
                shutil.rmtree(ours)
    return out


def _load_json(path: Path) -> Any:
    """A model-folder JSON file, read within :func:`core.config.read_json`'s limits (size, nesting)."""
    if not path.is_file():
        raise ArtifactError(f"{path}: file missing from the model folder")
    return read_json(path, "model-folder file", ArtifactError)


RETIRED_CONFIG_KEYS = (("data", "fps_hz"),)
"""``config.json`` keys older model folders hold that are no longer config: dropped on load (the frame
rate ``data.fps_hz`` is now the data's own frame period, ``meta.json``'s ``frame_dt_s``)."""


def _without_retired_keys(raw: Any) -> Any:
    if not isinstance(raw, dict):
        return raw
    out = dict(raw)
    for section, key in RETIRED_CONFIG_KEYS:
        if isinstance(out.get(section), dict) and key in out[section]:
            out[section] = {k: v for k, v in out[section].items() if k != key}
    return out


def _check_meta(meta: dict[str, Any], cfg: TrainConfig, path: Path) -> None:
    """The parts of ``meta.json`` a loaded model's decisions use: the shapes of ``fit_info``,
    ``history`` and ``versions``, and, where the config chose it, an operating threshold that is a
    probability."""
    for key, kind in (("fit_info", dict), ("history", list), ("versions", dict)):
        if key in meta and not isinstance(meta[key], kind):
            raise ArtifactError(f"{path}: {key} must be a JSON {'object' if kind is dict else 'array'}")
    fit_info = meta.get("fit_info", {})
    if cfg.eval.operating_point in ("held_out", "cv") and "operating_threshold" in fit_info:
        value = fit_info["operating_threshold"]
        top = float(np.nextafter(1.0, 2.0))  # above every probability: nothing warns
        if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 <= value <= top:
            raise ArtifactError(
                f"{path}: fit_info.operating_threshold must be a probability (0 to 1), got {value!r}"
            )


def _load_weights(net: torch.nn.Module, weights: Path) -> None:
    """Load ``model.pt`` into ``net``: a state_dict (``weights_only``) no larger than the weights the
    config describes, with exactly the config's tensors, each of its shape and finite. Anything else is
    a one-line :class:`ArtifactError` naming the file."""
    if not weights.is_file():
        raise ArtifactError(f"{weights}: file missing from the model folder")
    expected = net.state_dict()
    limit = 8 * sum(t.numel() * t.element_size() for t in expected.values()) + (1 << 20)
    size = weights.stat().st_size
    if size > limit:
        raise ArtifactError(f"{weights}: {size} bytes, far more than the weights config.json describes")
    try:
        state = torch.load(weights, map_location="cpu", weights_only=True)
    except Exception as exc:
        first = " ".join(str(exc).split())[:200]
        raise ArtifactError(f"{weights}: cannot read the state_dict ({type(exc).__name__}: {first})") from exc
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ArtifactError(f"{weights}: expected a state_dict (tensor names to tensors)")
    missing = [k for k in expected if k not in state]
    extra = [str(k) for k in state if k not in expected]
    if missing or extra:
        what = f"lacks tensor {missing[0]!r}" if missing else f"has tensor {extra[0]!r}"
        raise ArtifactError(f"{weights}: does not match config.json ({what})")
    for name, want in expected.items():
        got = state[name]
        if tuple(got.shape) != tuple(want.shape):
            raise ArtifactError(
                f"{weights}: does not match config.json (tensor {name!r} has shape {tuple(got.shape)}, "
                f"config.json gives {tuple(want.shape)})"
            )
        if got.dtype != want.dtype:
            raise ArtifactError(f"{weights}: tensor {name!r} is {got.dtype}, expected {want.dtype}")
        if got.is_floating_point() and not bool(torch.isfinite(got).all()):
            raise ArtifactError(f"{weights}: tensor {name!r} holds non-finite values (NaN or inf)")
    try:
        net.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        first = " ".join(str(exc).split())[:300]
        raise ArtifactError(f"{weights}: does not match config.json ({first})") from exc


def load_model(folder: str | Path) -> TrainedModel:
    """Read a model folder written by :func:`save_model`.

    Raises :class:`ArtifactError` naming the file when one is missing, unreadable or inconsistent.
    """
    root = Path(folder)
    if not root.is_dir():
        raise ArtifactError(f"{root}: model folder not found")
    raw_cfg = _without_retired_keys(_load_json(root / "config.json"))
    if not isinstance(raw_cfg, dict):
        raise ArtifactError(f"{root / 'config.json'}: expected a JSON object, got {type(raw_cfg).__name__}")
    try:
        cfg: TrainConfig = validate_config(raw_cfg, strict=True)
    except ModelsError as exc:
        raise ArtifactError(f"{root / 'config.json'}: {exc}") from exc
    norm_data = _load_json(root / "normalization.json")
    if not isinstance(norm_data, dict) or not {"mean", "std"} <= set(norm_data):
        raise ArtifactError(f"{root / 'normalization.json'}: expected a JSON object with 'mean' and 'std'")
    try:
        normalizer = Normalizer.from_json(norm_data, n_channels(cfg.data))
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(f"{root / 'normalization.json'}: {exc}") from exc
    meta = _load_json(root / "meta.json")
    metrics = _load_json(root / "metrics.json")
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or not isinstance(metrics, dict):
        bad = "meta.json" if not isinstance(meta, dict) or meta.get("format") != FORMAT else "metrics.json"
        raise ArtifactError(f"{root / bad}: unexpected content (format {FORMAT} expected)")
    _check_meta(meta, cfg, root / "meta.json")
    net = build_net(cfg.model, cfg.data)
    _load_weights(net, root / "model.pt")
    net.eval()
    return TrainedModel(
        config=cfg,
        net=net,
        normalizer=normalizer,
        fingerprint=str(meta.get("fingerprint", "")),
        history=list(meta.get("history", [])),
        fit_info=dict(meta.get("fit_info", {})),
        metrics=metrics,
        versions=dict(meta.get("versions", {})),
    )
