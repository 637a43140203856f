# label_noise: the paper's Fig. 7. A share of the collision training sequences is relabelled as
# non-collision (model.config.train.label_flip); the test data stay clean. The training data are
# the same for every cell (one simulated training set per network); only the model differs: one
# model per flip share (the model cache key is the data fingerprint plus the training config, so
# every flip share is trained once and reused on --resume). The report draws the
# label-noise curve (F1/AUC vs flip share with 95% CI) and names the first share whose F1 CI lies
# below the clean-label one. The grid is fine near 0 to test the paper's "beyond 2 %" claim.
# Measured (seed 41, about 10 minutes on 2 cores): F1 0.790 [0.750, 0.825] clean, 0.783 at 1 %,
# 0.770 at 2 %, 0.785 at 5 %, 0.732 at 10 %, 0.693 at 20 % (the first CI below the clean one),
# 0.627 at 30 %, 0.106 at 50 %; AUC 0.90 -> 0.88 at 10 % -> 0.81 at 50 %. This LSTM (all-prefix
# training, validation early stopping) holds its F1 to 5 % flips, more than the paper's 2 %.
# (Measured at the fixed threshold 0.5 and before conflict areas came from SUMO's lane geometry
# (issue 28); not rerun since.)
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
    model.config.train.label_flip: [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5]
