# paper_replication: the paper's experiment (section IV) on cross4.
# 975 evaluation runs at the occluded 4-way crossing with the 40/60 collision/non-collision split,
# the four models of Fig. 5 (LSTM, GRU, TCN, TTC baseline) trained on 975 separate runs with 5-fold
# cross-validation (Table I), every run perceived three ways from the same trajectories (twins): no
# buildings (reference), buildings with ego sensing only, buildings with V2V (penetration 1), for the
# warning time lost and the time V2V recovers (Fig. 3-4, WTL). Each model is also cross-validated on
# the ground-truth features (model.oracle): Table I puts it beside its oracle, the gap being what
# perception costs. The TTC baseline is the time until the two vehicle boxes touch at constant
# velocities (SUMO's SSM definition, from the perceived features and the ego's own speed), warning
# below a threshold fitted on the training folds. Near misses are reactive (the yielding driver brakes
# a reaction time after the other car is in sight and the TTC falls below 3 s): the hard protocol,
# where a near miss looks like a collision until the brake. About 20 minutes on 2 cores: use --workers or
# --executor ray --address auto.
#
#   sightline study run studies/paper_replication.yaml --out studies_out/paper --workers 16
name: paper_replication
description: >
  Replication of the paper's section IV on cross4: 975 runs (40% collisions), LSTM/GRU/TCN/TTC,
  5-fold validation, occluded ego-only vs cooperative twins and the reference without buildings.
seed: 2024
networks: [cross4]
runs: 975
scenario:
  collision_share: 0.40
  near_miss_share: 0.20
  near_miss_mechanism: reactive
occlusion: {enabled: true, buildings: network}
v2v: {penetration: 1.0}
model:
  kinds: [lstm, gru, tcn, ttc]
  retrain: per_network
  train_runs: 975
  cv_folds: 5
  oracle: true
  config:
    train: {epochs: 40}
evaluation: {twins: true, bootstrap: 500}
execution: {workers: 2, chunk_runs: 16, retries: 3}
