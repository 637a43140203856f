# parked_kerb: how much warning time do cars parked at the kerb cost, and does V2V give it back?
# Parked vehicles (scenario.parked: SUMO's passenger/delivery/truck/bus sizes at 1/10 scale, 80/12/5/3 %)
# stand along every kerb within 8 m of the encounter's junction, from none to a fully parked kerb
# (14 per 100 m of full-scale kerb; at most 15.4 fit with this mix); half of the junction's unused
# approach lanes also hold a vehicle waiting at the stop line. The encounters are the same in every
# cell (the static vehicles are drawn from their own stream after the plan; a blocked encounter is
# planned again and counted in blocked_resamples). Each cell is also perceived without buildings and
# static vehicles (reference) and, where V2V is on, without V2V, so WTL (what occlusion costs,
# buildings and parked vehicles together) and the time V2V recovers come out per cell, paired run by
# run. One LSTM per network, trained on a mid density with half the fleet equipped and the mode one-hot
# (it has seen ego-only, cooperative and occluded-by-vehicle tracks), at the quickstart's settings.
name: parked_kerb
description: >
  Kerb parking density (none to full) x V2V penetration (0, 1) on tjunction and helsinki_kamppi:
  warning time lost to buildings and parked vehicles, and the time V2V recovers.
seed: 31
networks: [tjunction, helsinki_kamppi]
runs: 300
scenario: {parked: {waiting_share: 0.5}}
v2v: {channel: {model: ideal}}
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 400
  train_set: {v2v.penetration: 0.5, scenario.parked.density_per_100m: 7.0}
  config:
    data: {mode_onehot: true, window: {anchor: full}, label: {kind: horizon, horizon_s: 2.0}}
    model: {hidden: 32}
    train: {epochs: 30, batch_size: 32, val_share: 0.25}
    eval: {operating_point: held_out, target_false_alarm: 0.1}
evaluation: {twins: true, matched_false_alarm: 0.1}
sweep:
  grid:
    scenario.parked.density_per_100m: [0.0, 4.0, 9.0, 14.0]
    v2v.penetration: [0.0, 1.0]
