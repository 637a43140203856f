# paper_occlusion: the paper's dedicated occluded intersection (section IV-C, Fig. 6; WTL in Fig. 4).
# Network paper_occlusion: two one-way roads crossing at right angles, one building filling the corner
# between the two approaches (1.0 m back from both road edges), so the cars' centre-to-centre sight
# line stays blocked until about 0.9 s before impact (median; sumo_nets/paper_occlusion/network.yaml).
# Only crossing encounters (the sampler would otherwise also draw rear-end runs on one road, which the
# building never hides), at least 3 s of approach so the unoccluded reference has time to warn, the
# paper's 40% collisions and 20% near misses.
# One evaluation cell of 200 runs with V2V on every car (penetration 1, the paper's ideal channel),
# perceived three ways from the same trajectories (twins): no buildings (reference), buildings with
# ego sensing only, buildings with V2V (main), for the warning time lost to the building (wtl_s) and
# the part of it V2V recovers (recovered_s; the paper: 1.35 s lost, all of it recovered).
# One LSTM trained on 600 separate runs of the same intersection without its building
# (model.train_set occlusion.enabled false: the paper's protocol, a model that learns on unoccluded
# encounters and meets the occluded intersection as a test case) at penetration 0.7 (about half the
# tracks, 0.7^2, carry V2V), with the mode one-hot, so it has seen onboard, cooperative and unobserved
# frames and knows which is which. Trained with the building instead, the unoccluded reference is a
# condition the model never saw (a target in sight from 8 m away): seed 6 gave WTL 0.77 s
# [0.71, 0.82] that way against 1.05 s [0.99, 1.12] with this protocol (random-brake near misses;
# 300 training runs gave 0.95). With reactive near misses (the default): WTL 0.96 s [0.87, 1.05],
# V2V recovering 3.17 s, while the twins alarm on 2 % of the safe runs and warn on 97-99 % of the
# collisions. A building 0.75 m from the road edges gave WTL 1.26 s, but only because that model
# spiked above 0.5 at every first sighting (the twins alarmed on 87 % of safe runs): read WTL beside
# the false alarms.
# (Trained on V2V-only data without the one-hot, the model never sees an unobserved track: in a trial
# it warned on every ego-only and reference run at frame 7, whatever it saw, so WTL ~ 0.)
# It is trained on whole tracks (window anchor full), every frame labelled with the run's outcome, so
# every frame the evaluation scores was supervised: with the default 15-frame window before the event,
# the unsupervised early frames of these long approaches fired at random (WTL -0.06 s in a trial).
# The warning time lost cannot exceed the first-sight delay: without buildings the 8 m camera range
# shows the other car 2.07 s before impact (mean), with them 0.98 s, so at most ~1.1 s.
# About 5 minutes on 2 cores (1.5 minutes with runs 50 and train_runs 150).
#
#   sightline study run paper_occlusion --out studies_out/paper_occlusion
name: paper_occlusion
description: >
  The paper's occluded intersection (Fig. 6): a corner building hides each approaching car from the
  other until shortly before the crossing; warning time lost with ego sensing only and recovered
  with V2V (penetration 1, ideal channel).
seed: 6
networks: [paper_occlusion]
runs: 200
scenario:
  collision_share: 0.40
  near_miss_share: 0.20
  encounters: [crossing]
  approach_min_s: 3.0
occlusion: {enabled: true, buildings: network}
v2v:
  penetration: 0.7
  channel: {model: ideal}
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 600
  train_set: {occlusion.enabled: false}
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
    v2v.penetration: [1.0]
