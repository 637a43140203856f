"""Model folders: save and load a :class:`models.training.TrainedModel`.

A folder holds ``model.pt`` (state_dict), ``config.json`` (the :class:`models.config.TrainConfig`),
``normalization.json`` (per-channel mean/std), ``meta.json`` (training-data fingerprint, versions of
torch/SUMO, fit details, loss history) and ``metrics.json`` (cross-validation results, may be ``{}``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from models.config import TrainConfig, validate_config
from models.dataset import Normalizer, channel_names, n_channels
from models.errors import ArtifactError, ModelsError
from models.nets import build_net
from models.training import TrainedModel

FORMAT = 1
FILES = ("model.pt", "config.json", "normalization.json", "meta.json", "metrics.json")


def _json_default(value: Any) -> Any:
    if hasattr(value, "item"):
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _dump(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=2, default=_json_default, allow_nan=True) + "\n")


def save_model(model: TrainedModel, folder: str | Path) -> Path:
    """Write ``model`` to ``folder`` (created if needed); returns the folder path."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    torch.save(model.net.state_dict(), out / "model.pt")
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


def _load_json(path: Path) -> Any:
    if not path.is_file():
        raise ArtifactError(f"{path}: file missing from the model folder")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ArtifactError(f"{path}: not valid JSON ({exc})") from exc


def load_model(folder: str | Path) -> TrainedModel:
    """Read a model folder written by :func:`save_model`.

    Raises :class:`ArtifactError` naming the file when one is missing, unreadable or inconsistent.
    """
    root = Path(folder)
    if not root.is_dir():
        raise ArtifactError(f"{root}: model folder not found")
    raw_cfg = _load_json(root / "config.json")
    try:
        cfg: TrainConfig = validate_config(raw_cfg)
    except ModelsError as exc:
        raise ArtifactError(f"{root / 'config.json'}: {exc}") from exc
    norm_data = _load_json(root / "normalization.json")
    try:
        normalizer = Normalizer.from_json(norm_data, n_channels(cfg.data))
    except (KeyError, TypeError, ValueError) as exc:
        raise ArtifactError(f"{root / 'normalization.json'}: {exc}") from exc
    meta = _load_json(root / "meta.json")
    metrics = _load_json(root / "metrics.json")
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or not isinstance(metrics, dict):
        bad = "meta.json" if not isinstance(meta, dict) or meta.get("format") != FORMAT else "metrics.json"
        raise ArtifactError(f"{root / bad}: unexpected content (format {FORMAT} expected)")
    weights = root / "model.pt"
    if not weights.is_file():
        raise ArtifactError(f"{weights}: file missing from the model folder")
    try:
        state = torch.load(weights, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ArtifactError(f"{weights}: cannot read the state_dict ({exc})") from exc
    net = build_net(cfg.model, cfg.data)
    try:
        net.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as exc:
        first = " ".join(str(exc).split())[:300]
        raise ArtifactError(f"{weights}: does not match config.json ({first})") from exc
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
