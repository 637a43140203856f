# helsinki_v2v: the quickstart question on real streets. helsinki_kamppi is imported from
# OpenStreetMap (sumo_nets/helsinki_kamppi/network.yaml): city blocks stand at the street edges, so
# cars approaching a junction hide each other behind real corners, and the junctions are the ones
# the map has (priority, divided roads, skewed crossings). Two cells from the same seeds differ only
# by V2V penetration (0: ego sensing only, 1: every car equipped, the paper's ideal channel); twins
# without buildings give the warning time lost to the buildings and the part V2V recovers.
# One LSTM trained on 300 separate runs of the same network (penetration 0.7, mode one-hot, whole
# tracks), like paper_occlusion. Crossing and merging encounters only (rear-end runs on one road are
# never hidden by a building). About 6 minutes on 2 cores.
# Measured (seed 12): the city blocks cost WTL 1.03 s [0.46, 1.60] with ego sensing only, and V2V
# gives back 2.56 s [1.57, 3.55] (it warns 1.5 s earlier than even the no-buildings twin). The model
# is weak here: F1 0.22 / AUC 0.69 ego only, 0.38 / 0.72 with V2V, run-level false alarms 0.50-0.60;
# 300 training runs over 2242 crossing or merging path pairs (skewed junctions, divided roads) are
# far fewer examples per geometry than on cross4. Raise model.train_runs before reading more into it.
#
#   sightline study run helsinki_v2v --out studies_out/helsinki_v2v
name: helsinki_v2v
description: >
  V2V on/off on real streets (central Helsinki from OpenStreetMap, QCar scale): warning time lost
  to the city blocks with ego sensing only, and recovered with V2V.
seed: 12
networks: [helsinki_kamppi]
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
  train_runs: 300
  config:
    data: {mode_onehot: true, window: {anchor: full}}
    model: {hidden: 32}
    train: {epochs: 40, batch_size: 32}
evaluation:
  twins: true
  bootstrap: 200
execution:
  workers: 2
  chunk_runs: 10
sweep:
  grid:
    v2v.penetration: [0.0, 1.0]
