"""``sightline study init``: a commented starting study, the first study a newcomer runs (V2V
penetration 0, 50% and 100% on one network), with the keys most studies change written out at their
defaults or a recommended value and pointers to the full reference (``docs/study-reference.md``)."""

from __future__ import annotations

import json
from pathlib import Path

from sightline.core.errors import ConfigError
from sightline.core.outputs import NAME_PATTERN, check_output_file
from sightline.core.writing import atomic_write_text
from sightline.studies.schema import DEFAULT_TRAIN_PENETRATION

TEMPLATE = """\
# A Sightline study, written by `sightline study init`. Every key, its default, unit and whether it
# can be swept: docs/study-reference.md (or `sightline study reference`). Check this file with
# `sightline study validate {file}`, run it with `sightline study run {file}`; the study folder
# (default studies_out/{name}) then holds report.html, the Answer first.
#
# The question: how much earlier does a collision warning come when the cars share their state by
# V2V? One cell per swept value; every cell simulates `runs` runs of the same sampled encounters.

# A name, not a path (letters, digits, _ . -).
name: {name}
description: >
  V2V penetration 0, 50% and 100% at {network}: warning time, detection and false alarms of an
  LSTM collision warning with ego sensing only and with cooperative perception.
seed: 0                      # same seed, same study
# `sightline nets list` shows the shipped networks; a network folder works too.
networks: [{network_yaml}]
runs: 100                    # evaluation runs per cell

# The simulate-config sections (sim, scenario, conflicts, occlusion, sensors, v2v) take any key of
# the reference, nested. A few that studies often change:
# scenario: {{collision_share: 0.4, near_miss_share: 0.2, encounters: [crossing, merging, following]}}
# occlusion: {{enabled: true, buildings: network}}   # or generated, with setback_m and size_m
# sensors: {{cameras: qcar_csi_front}}               # a rig: qcar_csi_front, qcar_csi_360, d435_rgb
# v2v: {{channel: {{model: ideal}}}}                   # or realistic: path loss, shadowing, latency

model:
  kinds: [lstm]              # lstm, gru, tcn, ttc; the first is the primary model
  retrain: per_network       # one model per network, trained on its own runs (per_cell, or none + path)
  train_runs: 100
  # Settings of the training runs only. A model that scores ego-only tracks must see some: without
  # this line the study would train at v2v.penetration {mix:g} anyway (the default mix).
  train_set: {{v2v.penetration: {mix:g}}}
  config:                    # the training config (`sightline train`'s keys)
    data: {{mode_onehot: true}}  # tell the model which frames its features come from (ego, V2V, none)
    train: {{epochs: 40}}

evaluation:
  twins: true                # also each run without buildings and without V2V: warning time lost, recovered
  bootstrap: 200             # resamples for the 95% confidence intervals

execution:
  workers: 2                 # worker processes (`study run --workers` overrides)

sweep:
  grid:                      # every combination of the lists; `zip:` takes lists row by row
    v2v.penetration: [0, 0.5, 1]
"""
"""The starting study; ``{name}``, ``{network}`` and ``{file}`` are filled in."""


def study_template(name: str, network: str, file: str = "study.yaml") -> str:
    """The text of a starting study named ``name`` on ``network`` (a shipped name or a folder)."""
    network_yaml = network if NAME_PATTERN.match(network) else json.dumps(network)
    return TEMPLATE.format(
        name=name, network=network, network_yaml=network_yaml, file=file, mix=DEFAULT_TRAIN_PENETRATION
    )


def write_study_template(path: Path, network: str = "cross4", force: bool = False) -> Path:
    """Write :func:`study_template` to ``path`` (the study named after the file); an existing file is
    kept unless ``force``, an unknown network is refused, each with a one-line :class:`ConfigError`."""
    from sightline.cosim.errors import NetworkError
    from sightline.cosim.networks import resolve_network

    if path.is_dir() and not path.is_symlink():
        raise ConfigError(f"{path}: is a folder; give the study file to write (e.g. {path / 'study.yaml'})")
    check_output_file(path, force, "study file")
    try:
        resolve_network(network)
    except NetworkError as exc:
        raise ConfigError(f"--network: {exc}") from None
    stem = path.name.removesuffix(".yaml").removesuffix(".yml")
    name = stem if NAME_PATTERN.match(stem) else "my_study"
    atomic_write_text(path, study_template(name, network, str(path)))
    return path
