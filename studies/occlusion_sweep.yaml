# occlusion_sweep: how close may corner buildings stand before the warning is lost?
# The corner buildings are generated from each network's junction geometry (studies/geometry.py)
# with a swept setback from the road edge (metres, 1/10 scale) and size; cross4 and tjunction; one
# LSTM per network trained on the network's own default geometry (setback 0.75 m, size 4 m), so the
# curves show how a fixed model degrades; V2V off to isolate occlusion. Paired differences across
# setbacks use the same seeds and run ids (same trajectories in every cell).
name: occlusion_sweep
description: >
  Building setback x size on cross4 and tjunction, ego sensing only: recall, median TTA and warning
  time lost against the setback of generated corner buildings.
seed: 11
networks: [cross4, tjunction]
runs: 300
occlusion: {enabled: true, buildings: generated, setback_m: 0.75, size_m: 4.0}
v2v: {penetration: 0.0}
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 400
  config: {train: {epochs: 20}}
sweep:
  grid:
    occlusion.setback_m: [0.1, 0.3, 0.75, 1.5, 3.0]
    occlusion.size_m: [2.0, 4.0]
