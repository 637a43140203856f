# quickstart: the README's main job, small enough for a laptop (1 to 2 minutes on 2 cores once
# installed, the first run's kernel compilation and the training included). One network (cross4 with its four corner
# buildings), 80 evaluation runs in each of two cells that differ only by V2V penetration (0 = ego
# sensing only, 1 = every vehicle equipped), an LSTM trained once on 640 separate runs of cross4 at
# penetration 0.7, so it has seen ego-only and cooperative tracks (mode one-hot) before it scores both
# cells and the ego-only twins, on whole tracks (window anchor full: every frame the streaming scorer
# reads was supervised); every frame scored with the streaming scorer, twins without buildings for the
# warning time lost. Ends by printing the report path.
#
# Why these settings (chosen on an independent replicate, seed 1 with 200 runs per cell, never on these
# runs; README, "What the quickstart shows"):
# - label.kind horizon: a frame is a positive when the impact is at most 2 s away. With the paper's run
#   label every frame of a collision run is positive, also the frames where nothing yet tells a
#   collision from a safe pass; the scores then sit near the collision share (0.47-0.52) and the
#   run-level decisions are a coin toss at any fixed threshold.
# - 640 training runs: prefix-level AUC at penetration 1 on the replicate 0.96 with 320, 0.97 with 640.
# - the decision threshold is chosen on the quarter of the training runs the fit holds out (also used
#   to stop early): the lowest at which at most 10 % (the default eval.target_false_alarm) of their
#   safe runs warn (eval.false_alarm_on safe, the default: a warned near miss is reported apart, as
#   "near misses warned"). Measured (seed 0, 2026-12-22): threshold 0.624 (held out: detection 1.00,
#   safe runs warned 0.09, near misses 0.48, 160 runs); in the evaluation cells detection 1.00 /
#   1.00, safe runs warned 0.11 / 0.15, near misses warned 0.76 / 0.59 (penetration 0 / 1). 5 % was
#   tried too: the held-out runs themselves showed it too strict (their detection fell to 0.71 at it).
#
#   sightline study run studies/quickstart.yaml --out studies_out/quickstart
name: quickstart
description: >
  V2V on/off at the occluded 4-way crossing cross4: does cooperative perception give back the
  warning time the corner buildings take away? A quickstart: 80 runs per cell on one network, penetration
  0 and 1 only, an LSTM trained on 640 runs. The full study of the same question, `v2v_penetration`
  (400 runs per cell, penetrations 0, 0.25, 0.5, 0.75 and 1), gives intervals about half as wide and the
  curve between no V2V and full V2V; `paper_occlusion` asks it on the paper's own occluded intersection.
seed: 0
networks: [cross4]
runs: 80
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
evaluation:
  twins: true
  bootstrap: 500
execution:
  workers: 2
  chunk_runs: 8
sweep:
  grid:
    v2v.penetration: [0.0, 1.0]
