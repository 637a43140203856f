"""Prefix-based temporal collision-risk models (LSTM, GRU, TCN, TTC baseline), training and metrics.

Nothing here imports SUMO.
"""
