# occlusion_sweep: how close may corner buildings stand before the warning is lost, and does the
# camera's field of view or the buildings limit sensing?
# The corner buildings are generated from each network's junction geometry (cosim/buildings.py)
# with a swept setback from the road edge (metres, 1/10 scale), seen through two camera rigs: the
# default front CSI camera (160 deg) and the D435 colour stream (55 deg). The building size was swept
# before (2 and 4 m) and did not matter: WTL equal to 0.01 s in every cell, because within the
# camera's 8 m range the sight line between two approaching cars meets a block near its inner corner;
# the size only changed what the 12 m LiDAR saw (study figures in the issue 10 note). cross4 and tjunction; one
# LSTM per network trained on the network's own default geometry (setback 0.75 m, size 4 m), so the
# curves show how a fixed model degrades; V2V off to isolate occlusion. Paired differences across
# setbacks use the same seeds and run ids: collision and safe runs keep their trajectories in every
# cell (a reactive near miss brakes when its driver sees the other car, so the buildings move that).
# The LSTM trains on whole tracks (window anchor full) so every frame the evaluation scores was
# supervised: with the default 15-frame event window the unsupervised early frames fired at random
# and cross4 showed WTL -0.11 s at 1.5 m. Measured with whole tracks, the LiDAR track hold and
# reactive near misses (front CSI camera, setback 0.1 -> 0.3 -> 0.75 -> 1.5 -> 3.0 m): cross4
# 0.33 -> 0.26 -> 0.11 -> -0.01 -> 0 s, tjunction 0.51 -> 0.42 -> 0.31 -> 0.14 -> 0 s; D435 0.08 and
# 0.16 s at 0.1 m. Prefix F1 counts every early frame of a collision run as a positive, so it reads
# low (0.17-0.38);
# AUC and the run-level figures are the ones to compare.
# (Measured at the fixed threshold 0.5 and before conflict areas came from SUMO's lane geometry
# (issue 28); not rerun since.)
name: occlusion_sweep
description: >
  Building setback x camera rig on cross4 and tjunction, ego sensing only: recall, median TTA and
  warning time lost against the setback of generated corner buildings, with a wide and a narrow camera.
seed: 11
networks: [cross4, tjunction]
runs: 300
occlusion: {enabled: true, buildings: generated, setback_m: 0.75, size_m: 4.0}
v2v: {penetration: 0.0}
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 400
  config: {data: {window: {anchor: full}}, train: {epochs: 20}}
evaluation: {twins: true}
sweep:
  grid:
    occlusion.setback_m: [0.1, 0.3, 0.75, 1.5, 3.0]
    sensors.cameras: [qcar_csi_front, d435_rgb]
