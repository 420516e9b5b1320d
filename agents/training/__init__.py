"""Training robot policies with stable-baselines3: the run, the default recipe, the batched
vector envs, imitation warm starts, demonstrations, curves and the shipped-policy defaults."""
