# v2v_penetration: how many vehicles must carry an OBU for V2V to give the warning time back?
# cross4 with its buildings; the penetration (probability each vehicle is equipped, drawn per run)
# sweeps 0..1; each cell is also perceived with buildings and no V2V (ego only) and without buildings
# (reference), so WTL and the time recovered by V2V come out per cell. One LSTM for the network, trained
# at penetration 0.7 with the mode one-hot, so every cell and twin feeds it tracks of a kind it has seen,
# on whole tracks (window anchor full), so every frame the streaming scorer reads was supervised; with
# the quickstart's model settings (chosen there on an independent replicate, studies/quickstart.yaml):
# 2 s horizon labels, 640 training runs, and the decision threshold chosen on the quarter of the
# training runs the fit holds out (at most 10 % of their safe runs warned), not a fixed 0.5.
# The report compares the cells twice: at the model's own threshold (one for every cell and twin), and
# with each side at its own threshold for at most 10 % warned safe runs, chosen post hoc on its
# evaluation runs (evaluation.matched_false_alarm: the rows "thresholds matched post hoc to 0.10 safe
# false alarms"), so no cell buys warning time by warning more. Measured (seed 21, 2026-12-22, 224 s
# on 2 cores): threshold 0.714 (held out: detection 0.98, safe runs warned 0.09, 160 runs).
#   At it, penetration 0 -> 1: detection 0.98 -> 0.99, safe runs warned 0.08 -> 0.06, near misses
#   warned 0.25 -> 0.37, mean warning 0.63 -> 1.27 s; V2V recovered 0.04 / 0.18 / 0.37 / 0.64 s
#   [0.55, 0.73] at 0.25 / 0.5 / 0.75 / 1 (at 1: crossings 0.79 s, following 0.51 s, merges 0.48 s);
#   the buildings cost 0.05 s [0.02, 0.08] ego only (crossings 0.09 s, following and merges n.s.).
#   At matched false alarms (0.09 safe runs warned on every side): V2V recovered 0.03 / 0.24 / 0.50 /
#   0.76 s [0.68, 0.85] (at 1: crossings 0.84 s, following 0.65 s, merges 0.72 s) and the buildings
#   cost 0.29 s [0.24, 0.33] (crossings 0.34, following 0.22, merges 0.27 s). The two readings of the
#   building cost differ because at the one threshold the no-building twin warns fewer safe runs
#   (0.063 against 0.075): matched, it may warn earlier. V2V gives back more than the buildings take:
#   its messages carry the other car's true state, and the leader of a following pair gets a view of
#   the follower that its front camera never has.
name: v2v_penetration
description: >
  V2V penetration 0-100% at the occluded crossing: median TTA, WTL and time recovered by V2V.
seed: 21
networks: [cross4]
runs: 400
v2v: {channel: {model: ideal}}
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 640
  train_set: {v2v.penetration: 0.7}
  config:
    data: {mode_onehot: true, window: {anchor: full}, label: {kind: horizon, horizon_s: 2.0}}
    model: {hidden: 32}
    train: {epochs: 40, batch_size: 32, val_share: 0.25}
    eval: {operating_point: held_out, target_false_alarm: 0.1}
evaluation: {twins: true, matched_false_alarm: 0.1}
sweep:
  grid:
    v2v.penetration: [0.0, 0.25, 0.5, 0.75, 1.0]
