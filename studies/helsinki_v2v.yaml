# helsinki_v2v: the quickstart question on real streets. helsinki_kamppi is imported from
# OpenStreetMap (sumo_nets/helsinki_kamppi/network.yaml): city blocks stand at the street edges, so
# cars approaching a junction hide each other behind real corners, and the junctions are the ones
# the map has (priority, divided roads, skewed crossings). Two cells from the same seeds differ only
# by V2V penetration (0: ego sensing only, 1: every car equipped, the paper's ideal channel); twins
# without buildings give the warning time lost to the buildings and the part V2V recovers.
# One LSTM trained on 300 separate runs of the same network (penetration 0.7, mode one-hot, whole
# tracks), like paper_occlusion. Crossing and merging encounters only (rear-end runs on one road are
# never hidden by a building). About 10 minutes on 2 cores.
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
