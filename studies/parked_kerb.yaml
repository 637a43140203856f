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
# Measured (seed 31, 2026-12-22, 379 s on 2 cores; mean warning over collision runs, paired 95% CIs):
#   tjunction (one building, open corners): ego only, density 0 -> 4 / 9 / 14 per 100 m costs
#   0.02 s (n.s.) / 0.13 s [0.04, 0.23] / 0.16 s [0.08, 0.23] of warning; WTL (buildings and parked
#   vehicles together) 0.18 / 0.20 / 0.32 / 0.34 s; V2V recovers 0.47 / 0.54 / 0.67 / 0.68 s, so with
#   every car equipped the parked cars cost nothing (+0.05 s). Camera / LiDAR occluded_vehicle shares
#   before impact 0.001 -> 0.089 / 0.141 (about 53 parked cars within 8 m at 14 per 100 m).
#   helsinki_kamppi: density changes nothing (-0.01 / -0.02 / -0.01 s, n.s.): the city blocks stand at
#   the street edges and already hide what the kerb would; V2V recovers 0.21 s [0.06, 0.36]. Its WTL is
#   inverted (-0.16 s: the no-building twin warns later) although the twin sees the other car earlier
#   (first ego track 3.41 s before the end of a collision run against 2.91 s): the model, trained on
#   occluded tracks only, rises fastest on a car that appears close out of a corner and more slowly on
#   one tracked from afar, which only the twin shows; the twin measures the model as much as the
#   buildings there. On cross4,
#   whose corner blocks stand 0.75 m back, a first run gave no significant density effect either.
#   No encounter was blocked (blocked_resamples 0 in all 5,600 drives).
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
