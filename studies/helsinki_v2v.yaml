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
# holds out (at most 10 % of its safe runs warned, the default). Crossing and merging encounters only
# (rear-end runs on one road are never hidden by a building). About 4 minutes on 2 cores (223 s).
# Evaluation runs are drawn apart from the training runs (their own seeds): a held-out set per district.
# Measured (seed 12, 2026-12-22, 737 s on 2 busy cores), Kamppi / Kluuvi, ego only -> V2V:
#   threshold 0.709 / 0.669 (held-out: detection 0.99 / 1.00, safe runs warned 0.09 / 0.10);
#   detection 1.00 everywhere; safe runs warned 0.08 -> 0.08 / 0.05 -> 0.12 (Kluuvi's V2V cell just
#   past the target, CI [0.05, 0.20]); near misses warned 0.59 -> 0.56 / 0.32 -> 0.47; run-level AUC
#   0.98 -> 1.00 / 1.00 -> 0.98; prefix AUC 0.79 -> 0.97 / 0.84 -> 0.97;
#   the city blocks cost 0.04 s [-0.02, 0.10] (n.s.) / 0.15 s [0.08, 0.21] ego only (crossings 0.03 n.s.
#   / 0.11 s, merges 0.06 n.s. / 0.34 s); V2V recovered 0.51 s [0.26, 0.84] / 0.69 s [0.39, 0.99]
#   (crossings 0.38 / 0.67 s, merges 1.35 n.s. / 0.83 s). An earlier run of the same commit's code on
#   another machine chose thresholds 0.614 / 0.662 and gave close figures (buildings 0.10 / 0.19 s, V2V
#   0.54 / 0.58 s): its trained weights differed; the cause was not found (a stale numba kernel cache
#   on that machine is one candidate).
# Before (run labels, 300 training runs, threshold 0.5, Kamppi only): F1 0.22 / AUC 0.69 ego only,
# 0.38 / 0.72 with V2V, false alarms 0.50-0.60; the run label (every frame of a collision run
# positive) was most of that, as on cross4. What keeps the ego-only prefix AUC at 0.79 / 0.84 is
# perception, not the model or the task: the camera's 8 m range at street scale (52 % / 60 % of the
# pre-impact frames have the other car out of range, 11 % / 9 % behind a building), so many early
# prefixes carry nothing to score; with V2V on the ideal channel every frame carries the other car's
# true state (the oracle's input) and the same model reaches 0.97 on both districts.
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
