# channel_loss: where do V2V message loss and latency start to cost warning time? A realistic V2V
# channel (10 Hz broadcasts, path loss, building shadowing, latency) at cross4, every vehicle equipped,
# swept one key at a time (zip rows): extra random loss 0 -> 1 at the channel's own 2 ms latency, then
# the fixed latency 0.1 -> 0.5 s without extra loss. loss 1 delivers nothing: its frames are exactly
# the ego-only twin's (checked), so it is the floor, and no cell needs twins (the channel never
# changes what the ego's own sensors see). summary.csv gives per cell the channel as the receivers met
# it (v2v_delivery_ratio, v2v_message_age_s, v2v_usable_ratio), beside the Answer's effect on warning.
# What it shows (100 runs per cell, 44 collisions): the fusion uses a message up to
# sensors.fusion.max_age_s = 0.5 s old, carried to the frame by the extrapolation, so a loss leaves a
# usable message as long as one of the last ~5 broadcasts arrived: at loss 0.5 the delivery ratio
# halves (0.96 -> 0.57) but 91 % of the frames still hold a usable message and the warning drops by
# 0.03 s of the 1.9 s V2V recovers; 0.7: -0.10 s, 0.9: -0.24 s (usable 34 %), 0.95: -0.63 s,
# 0.99: -1.32 s, 1: -1.90 s (ego only). Latency costs through the extrapolation (0.1 s: -0.03 s,
# 0.3 s: -0.14 s, 0.45 s: -0.30 s) and falls off a cliff at max_age_s: from 0.5 s no message is young
# enough, the same -1.90 s as loss 1. Detection stays 0.93-1.0; false alarms 0.50-0.59 (n.s.).
# Cost: 15 cells x 100 runs + 400 training runs, 8 min wall on 2 shared cores (about 4 CPU-min).
# Needs the sensor pipeline (perception: pipeline) for the realistic channel. One LSTM per network,
# trained on the realistic channel without extra loss at penetration 0.7 (mode one-hot: it has seen
# ego-only and cooperative tracks) on whole tracks (window anchor full), so the sweep shows the cost of
# losses the model never saw.
# (Measured at the fixed threshold 0.5, before a model chose its own operating point and before
# conflict areas came from SUMO's lane geometry (issue 28); the false alarms above are every run
# without a collision at 0.5. Not rerun since.)
name: channel_loss
description: >
  Extra V2V message loss 0-100% and latency 0-0.5 s on a realistic channel at cross4: where the
  loss of messages starts to cost warning time.
seed: 31
networks: [cross4]
runs: 100
perception: pipeline
v2v: {penetration: 1.0, channel: {model: realistic}}
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 400
  train_set: {v2v.penetration: 0.7}
  config: {data: {mode_onehot: true, window: {anchor: full}}, train: {epochs: 20}}
sweep:
  zip:
    v2v.channel.loss: [0.0, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    v2v.channel.latency.fixed_s: [0.002, 0.002, 0.002, 0.002, 0.002, 0.002, 0.002, 0.002, 0.002,
                                  0.1, 0.2, 0.3, 0.4, 0.45, 0.5]
