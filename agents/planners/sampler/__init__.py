"""``predictive-sampler``: sampled (speed, turn) commands scored against the forecasts, and
its compiled kernels."""
