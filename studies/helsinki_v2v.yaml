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
# Measured (seed 12, 2026-12-22, 208 s on 2 cores, after the conflict-area cache fix below), Kamppi /
# Kluuvi, ego only -> V2V: threshold 0.652 / 0.683 (held out: detection 0.98, safe runs warned 0.09);
#   detection 1.00 -> 1.00 / 0.98 -> 1.00; safe runs warned 0.05 -> 0.16 / 0.03 -> 0.11; near misses
#   warned 0.47 -> 0.47 / 0.29 -> 0.35; run-level AUC 0.99 -> 0.99 / 0.98 -> 0.96; prefix AUC 0.80 ->
#   0.97 / 0.84 -> 0.97; V2V recovered 0.28 s [0.06, 0.45] / 0.89 s [0.61, 1.28] (crossings 0.30 /
#   0.88 s, merges 0.12 n.s. / 1.00 s); the city blocks cost Kluuvi 0.22 s [0.13, 0.33] ego only and
#   Kamppi nothing: its no-building twin warns 0.16 s [0.03, 0.34] LATER, though it sees the other car
#   earlier (first ego track 3.52 s before the end of a collision run against 2.81 s; the model, trained on occluded tracks, reacts most to a car that appears close out of a
#   corner; studies/parked_kerb.yaml measures the same on Kamppi).
#   Before the fix (same seed; 737 s on busy cores): threshold 0.709 / 0.669, blocks 0.04 s n.s. /
#   0.15 s, V2V 0.51 / 0.69 s, and another machine's run of that code gave thresholds 0.614 / 0.662.
#   The cause: the run planner cached conflict areas by path id, and on these grids two paths between
#   the same lanes by different streets share an id (24 on Kamppi, 56 on Kluuvi), so a few runs per
#   cell depended on which chunks their worker had run before; the training sets changed with them,
#   and the trained weights with those. That a few changed training runs move these figures by more
#   than their intervals says the intervals (bootstrap over evaluation runs) leave out the variance of
#   training itself.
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
