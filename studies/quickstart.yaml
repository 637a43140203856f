# quickstart: the README's main job, small enough for a laptop (< 3 minutes on 2 cores, training
# included). One network (cross4 with its four corner buildings), 80 evaluation runs in each of two
# cells that differ only by V2V penetration (0 = ego sensing only, 1 = every vehicle equipped), an
# LSTM trained once on 80 separate runs of cross4 (40 epochs, about a second) at penetration 0.7, so it has
# seen ego-only and cooperative tracks (mode one-hot) before it scores both cells and the ego-only twins,
# on whole tracks (window anchor full: every frame the streaming scorer reads was supervised);
# every frame scored with the streaming scorer, twins without buildings for the warning time lost. Ends
# by printing the report path.
#
#   sightline study run studies/quickstart.yaml --out studies_out/quickstart
name: quickstart
description: >
  V2V on/off at the occluded 4-way crossing cross4: does cooperative perception give back the
  warning time the corner buildings take away?
seed: 0
networks: [cross4]
runs: 80
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 80
  train_set: {v2v.penetration: 0.7}
  config:
    data: {mode_onehot: true, window: {anchor: full}}
    model: {hidden: 32}
    train: {epochs: 40, batch_size: 32}
evaluation:
  twins: true
  bootstrap: 100
execution:
  workers: 2
  chunk_runs: 8
sweep:
  grid:
    v2v.penetration: [0.0, 1.0]
