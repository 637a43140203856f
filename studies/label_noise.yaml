# label_noise: the paper's Fig. 7. A share of the collision training sequences is relabelled as
# non-collision (model.config.train.label_flip); the test data stay clean. The training data are
# the same for every cell (one simulated training set per network); only the model differs: one
# model per flip share (the model cache key is the data fingerprint plus the training config, so
# every flip share is trained once and reused on --resume). The report draws the
# label-noise curve (F1/AUC vs flip share with 95% CI).
name: label_noise
description: >
  Robustness to label noise: F1 and AUC against the share of flipped collision training labels.
seed: 41
networks: [cross4]
runs: 400
model:
  kinds: [lstm]
  retrain: per_network
  train_runs: 600
  config: {train: {epochs: 20}}
evaluation: {twins: false}
sweep:
  grid:
    model.config.train.label_flip: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
