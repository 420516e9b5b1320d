"""``predictive-mpc``: sampling-based model-predictive control over the forecasts, with its
cost, compiled kernels, numpy reference and track memory."""
