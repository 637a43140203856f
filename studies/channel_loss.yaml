# channel_loss: a realistic V2V channel (path loss, building shadowing, latency) with extra random
# message loss swept against penetration (two-key sweep: the report draws a median-TTA heatmap).
# Needs the sensor pipeline (perception: pipeline) for the realistic channel. One LSTM per network,
# trained on the realistic channel without extra loss at penetration 0.7 (mode one-hot: it has seen
# ego-only and cooperative tracks) on whole tracks (window anchor full), so the sweep shows the cost of
# losses the model never saw.
name: channel_loss
description: >
  Extra V2V message loss x penetration on a realistic channel at cross4: median TTA heatmap.
seed: 31
networks: [cross4]
runs: 300
perception: pipeline
v2v: {channel: {model: realistic}}
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 400
  train_set: {v2v.penetration: 0.7}
  config: {data: {mode_onehot: true, window: {anchor: full}}, train: {epochs: 20}}
evaluation: {twins: true}
sweep:
  grid:
    v2v.channel.loss: [0.0, 0.1, 0.3, 0.5]
    v2v.penetration: [0.5, 1.0]
