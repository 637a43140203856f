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
# One LSTM trained on 1200 separate runs of the same intersection without its building
# (model.train_set occlusion.enabled false: the paper's protocol, a model that learns on unoccluded
# encounters and meets the occluded intersection as a test case) at penetration 0.7 (about half the
# tracks, 0.7^2, carry V2V), with the mode one-hot, so it has seen onboard, cooperative and unobserved
# frames and knows which is which. Trained with the building instead, the unoccluded reference is a
# condition the model never saw (a target in sight from 8 m away): seed 6 gave WTL 0.77 s
# [0.71, 0.82] that way against 1.05 s [0.99, 1.12] with this protocol (random-brake near misses).
# Measured with reactive near misses (the default), 75 twins at seed 6 / 83 at seed 7:
#   train_runs 1200: WTL 1.04 s [0.95, 1.13] / 1.12 [0.98, 1.27], V2V recovering 2.98 / 2.61 s,
#                    AUC 0.967 / 0.945;
#   train_runs 600:  WTL 0.96 s [0.87, 1.05] / 1.13 [0.99, 1.28], recovering 3.17 / 3.20 s,
#                    AUC 0.957 / 0.925.
# The 600-run model missed 2 of the 75 reference collisions at seed 6 (each a twin with WTL <= 0);
# with 1200 runs none is missed and the reference warns 0.15 s after first sight (0.23 s before).
# Its reference twin alarms on 28 % of the safe runs at seed 6 (2 % with 600 runs; 15 % and 21 % at
# seed 7), so read WTL beside the false alarms. The seed moves WTL by 0.1-0.2 s.
# A building 0.75 m from the road edges gave WTL 1.26 s, but only because that model
# spiked above 0.5 at every first sighting (the twins alarmed on 87 % of safe runs).
# The ego's own speed as an input (data.ego_speed) looks like a cue to this model: in a trial its
# twins alarmed on 55-64 % of safe runs and WTL fell to 0.21 s.
# (Trained on V2V-only data without the one-hot, the model never sees an unobserved track: in a trial
# it warned on every ego-only and reference run at frame 7, whatever it saw, so WTL ~ 0.)
# It is trained on whole tracks (window anchor full), every frame labelled with the run's outcome, so
# every frame the evaluation scores was supervised: with the default 15-frame window before the event,
# the unsupervised early frames of these long approaches fired at random (WTL -0.06 s in a trial).
# The warning time lost cannot exceed the first-sight delay: without buildings the 8 m camera range
# shows the other car 2.07 s before impact (mean), with them 0.98 s, so at most ~1.1 s.
# The operating point (issue 28): the threshold is chosen on the quarter of the training runs the fit
# holds out (train.val_share 0.25, the default) for at most 10 % false alarms, counted here on every
# held-out run without a collision (eval.false_alarm_on: non_collision), not on the safe runs only
# (the default): those held-out runs have no building and penetration 0.7, so they do not stand for the
# evaluation cell, and at the safe-runs target (threshold 0.47) the V2V cell warned 0.26 of its safe
# runs. Counting the near misses too gives the margin. Measured (seed 6, 2026-12-22): threshold 0.855
# (there detection 0.83, safe runs warned 0.00, near misses 0.16); in the V2V cell detection 0.95,
# mean warning 2.81 s (the paper: up to 1.75 s ego only, about 2.3 s with V2V), safe runs warned
# 0.00, near misses warned 0.35; the buildings cost 0.65 s [0.56, 0.75] and V2V recovered 2.45 s
# [2.24, 2.68]. With 2 s horizon labels instead: detection 0.97, safe 0.00, but mean warning 1.60 s
# (the horizon caps it). The figures above (WTL 1.04 s and the trials) were measured at the fixed
# threshold 0.5, where the V2V cell warned 0.81 of the near misses and 0.04 of the safe runs; a
# stricter threshold warns later, so the loss it measures is smaller.
# About 75 s on 2 cores (73 s measured).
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
  train_runs: 1200
  train_set: {occlusion.enabled: false}
  config:
    data: {mode_onehot: true, window: {anchor: full}}
    model: {hidden: 32}
    train: {epochs: 40, batch_size: 32}
    eval: {false_alarm_on: non_collision}
evaluation:
  twins: true
  bootstrap: 200
execution:
  workers: 2
  chunk_runs: 10
sweep:
  grid:
    v2v.penetration: [1.0]
