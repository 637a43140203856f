# paper_replication: the paper's experiment (section IV) on cross4, under two protocols.
# Each protocol is one cell of 975 evaluation runs at the occluded 4-way crossing with the 40/60
# collision/non-collision split, and its own training set of 975 runs (retrain: per_cell):
#   (a) near_miss_share 0: the paper's protocol. The non-collision runs are what uniform sampling
#       yields; close passes occur as they come, no driver brakes on purpose.
#   (b) near_miss_share 0.2: the hard protocol. A fifth of the runs are caused near misses: the
#       yielding driver brakes a reaction time after the other car is in sight and the TTC falls below
#       3 s (near_miss_mechanism: reactive), so a near miss looks like a collision until the brake.
# The four models of Fig. 5 (LSTM, GRU, TCN, TTC baseline) are cross-validated with 5 folds on each
# protocol's training set (Table I, one block per protocol: "trained on" names the cell). Each model is
# also cross-validated on the ground-truth features (model.oracle): Table I puts it beside its oracle,
# the gap being what perception costs; and with the V2V intent channels (model.intent: the TTC along
# both routes when broadcasts also carry the sender's route, beyond the paper's kinematic messages),
# because eq. (11)'s features do not say which path the other car takes, and that limits precision.
# The cells are scored with the perceiving models. The TTC baseline is the time until the two vehicle
# boxes touch at constant velocities (SUMO's SSM definition, from the perceived features and the ego's
# own speed), warning below a threshold fitted on the training folds. No twins: models trained at
# penetration 1 (every track cooperative, Table I's protocol) have never seen an ego-only track and
# alarmed on every ego-only twin from its first frame (warning time lost 0.00 s, V2V "costing" 1.1 s),
# so the schema refuses twins here; the warning time lost to occlusion (Fig. 4) is paper_occlusion's,
# whose model trains at penetration 0.7.
# Batches stay random: with train.batching: recurrent (length-sorted LSTM/GRU batches) the study took
# 942 CPU s instead of 1531, Table I stayed inside its fold CIs, but the final GRU's false alarms on
# protocol (a) went 0.10 -> 0.24 and its recall on (b) 0.26 -> 0.19, beyond their CIs (issue 30).
# About 1,550 CPU seconds (measured for issue 30), some 13 minutes on 2 idle cores: use --workers or
# --executor ray --address auto for more cores.
#
#   sightline study run studies/paper_replication.yaml --out studies_out/paper --workers 16
name: paper_replication
description: >
  Replication of the paper's section IV on cross4 under two protocols (near_miss_share 0: the paper's;
  0.2: caused near misses): 975 runs each (40% collisions), LSTM/GRU/TCN/TTC, their ground-truth
  oracles and their V2V-intent variants with 5-fold validation per protocol.
seed: 2024
networks: [cross4]
runs: 975
scenario:
  collision_share: 0.40
  near_miss_mechanism: reactive
occlusion: {enabled: true, buildings: network}
v2v: {penetration: 1.0}
sweep:
  zip:
    scenario.near_miss_share: [0.0, 0.20]
model:
  kinds: [lstm, gru, tcn, ttc]
  retrain: per_cell
  train_runs: 975
  cv_folds: 5
  oracle: true
  intent: true
  config:
    train: {epochs: 40}
evaluation: {twins: false, bootstrap: 500}
execution: {workers: 2, chunk_runs: 16, retries: 3}
