"""Scripted planners: policies that compute the robot's command from the observation
(and the forecasts in it) without learned weights."""
