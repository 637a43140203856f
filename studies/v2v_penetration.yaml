# v2v_penetration: how many vehicles must carry an OBU for V2V to give the warning time back?
# cross4 with its buildings; the penetration (probability each vehicle is equipped, drawn per run)
# sweeps 0..1; each cell is also perceived with buildings and no V2V (ego only) and without buildings
# (reference), so WTL and the time recovered by V2V come out per cell. One LSTM for the network, trained
# at penetration 0.7 with the mode one-hot, so every cell and twin feeds it tracks of a kind it has seen,
# on whole tracks (window anchor full), so every frame the streaming scorer reads was supervised; with
# the quickstart's model settings (chosen there on an independent replicate, studies/quickstart.yaml):
# 2 s horizon labels, 640 training runs, and the decision threshold chosen on the quarter of the
# training runs the fit holds out (at most 10 % false alarms there), not a fixed 0.5.
# Read its following encounters with care (seed 21, measured 2026-12-22): ego only, the model ranks
# them almost perfectly (run-level AUC 0.99) but their collision runs peak at a median risk of 0.76,
# below the one threshold (0.835) chosen on the mixed training runs, so only 15 % are warned; with V2V
# they peak at 0.93 and 97 % are warned. Part of "V2V recovers 0.47 s when one car follows the other"
# is this single operating point, not new information: comparing cells at equal false-alarm rates
# (one threshold per cell or per perception mode) is issue 28's work.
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
