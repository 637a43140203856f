# perception_gap: what perception costs under the paper's protocol, and what closes the gap.
# Three cells at the occluded crossing (cross4), each with its own training set of 975 runs (40 %
# collisions, no planned brake: the paper's protocol, as in paper_replication's first cell):
#   ego only (penetration 0) with the default rig (qcar_csi_front: the front CSI camera),
#   ego only with the four-camera 360 deg rig (qcar_csi_360): the sensing lever,
#   every car equipped (penetration 1) on the realistic channel: the V2V lever.
# LSTM and the TTC baseline are cross-validated with 5 folds on each training set beside their
# ground-truth oracle (model.oracle): Table I's "perceived" vs "ground truth" rows per cell are what
# perception costs; the ideal channel at penetration 1 hands the receiver the true state, so its gap is
# ~0 by construction (paper_replication) and it is not repeated here. No twins: the warning time lost
# to the buildings needs a model trained on a mix of ego-only and cooperative tracks (paper_occlusion).
# About 10 minutes on 2 cores (508 s measured). Measured (5-fold means, F1 / AUC; oracle 0.909 / 0.958
# in every cell, the trajectories being the same): LSTM ego only 0.727 / 0.826, ego only 360 deg
# 0.751 / 0.857, V2V realistic 0.917 / 0.961 (README, "What limits Table I").
# (Measured at the fixed threshold 0.5 and before conflict areas came from SUMO's lane geometry
# (issue 28); not rerun since.)
#
#   sightline study run studies/perception_gap.yaml --out studies_out/perception_gap --workers 16
name: perception_gap
description: >
  Perceived vs ground-truth-oracle Table I under the paper's protocol at cross4: ego only with the
  front CSI camera, ego only with the 360 deg rig, and V2V at penetration 1 on the realistic channel.
seed: 2024
networks: [cross4]
runs: 200
scenario:
  collision_share: 0.40
  near_miss_share: 0.0
occlusion: {enabled: true, buildings: network}
sweep:
  zip:
    v2v.penetration: [0.0, 0.0, 1.0]
    sensors.cameras: [qcar_csi_front, qcar_csi_360, qcar_csi_front]
    v2v.channel.model: [ideal, ideal, realistic]
model:
  kinds: [lstm, ttc]
  retrain: per_cell
  train_runs: 975
  cv_folds: 5
  oracle: true
  config:
    train: {epochs: 40}
evaluation: {twins: false}
execution: {workers: 2, chunk_runs: 16, retries: 3}
