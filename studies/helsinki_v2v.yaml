# helsinki_v2v: the quickstart question on real streets, in two districts of central Helsinki
# imported from OpenStreetMap the same way (sumo_nets/helsinki_kamppi/network.yaml; helsinki_kluuvi
# was added with no setting below changed for it): city blocks stand at the street edges, so
# cars approaching a junction hide each other behind real corners, and the junctions are the ones
# the map has (priority, divided roads, skewed crossings). Two cells from the same seeds differ only
# by V2V penetration (0: ego sensing only, 1: every car equipped, the paper's ideal channel); twins
# without buildings give the warning time lost to the buildings and the part V2V recovers.
# One LSTM per district trained on 900 separate runs of its network (penetration 0.7, mode one-hot, whole
# tracks) with the quickstart's model settings (chosen there on an independent cross4 replicate, not on
# these runs): 2 s horizon labels and the threshold chosen on the quarter of the training runs the fit
# holds out (at most 10 % false alarms there). Crossing and merging encounters only (rear-end runs on
# one road are never hidden by a building). About 2 minutes per district on 2 cores.
# Measured on helsinki_kamppi alone, before helsinki_kluuvi was added (seed 12, 2026-12-22):
# threshold 0.778 (held-out detection 0.96, false alarms 0.10);
# detection 0.96 / 0.98 (ego only / V2V) at false alarms 0.11 / 0.11 (safe runs 0.04 / 0.07); run-level
# AUC 0.98 / 0.98, prefix AUC 0.79 / 0.97; V2V gives back 0.27 s [0.17, 0.39] of warning (crossings
# 0.26 s [0.10, 0.41]), while the city blocks cost only 0.08 s [0.00, 0.17] ego only. Before (run
# labels, 300 training runs, threshold 0.5): F1 0.22 / AUC 0.69 ego only, 0.38 / 0.72 with V2V, false
# alarms 0.50-0.60; the run label (every frame of a collision run positive) was most of that, as on
# cross4. What keeps the ego-only prefix AUC at 0.79: the camera's 8 m range at street scale (52 % of
# the pre-impact frames have the other car out of range, 16 % behind a building), so many early
# prefixes carry nothing to score (issue 28, point 3, is not closed by this).
#   sightline study run helsinki_v2v --out studies_out/helsinki_v2v
name: helsinki_v2v
description: >
  V2V on/off on real streets (two districts of central Helsinki from OpenStreetMap, Kamppi and
  Kluuvi, QCar scale): warning time lost to the city blocks with ego sensing only, and recovered
  with V2V.
seed: 12
networks: [helsinki_kamppi, helsinki_kluuvi]
runs: 150
scenario:
  encounters: [crossing, merging]
  approach_min_s: 2.0
v2v:
  penetration: 0.7
  channel: {model: ideal}
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 900
  config:
    data: {mode_onehot: true, window: {anchor: full}, label: {kind: horizon, horizon_s: 2.0}}
    model: {hidden: 32}
    train: {epochs: 40, batch_size: 32, val_share: 0.25}
    eval: {operating_point: held_out, target_false_alarm: 0.1}
evaluation:
  twins: true
  bootstrap: 200
execution:
  workers: 2
  chunk_runs: 10
sweep:
  grid:
    v2v.penetration: [0.0, 1.0]
