"""The torch networks a loaded policy runs: the residual prior policies, the people-as-a-set
features extractor and the planner command entry they read."""
