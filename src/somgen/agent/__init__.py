"""Baseline agents: a grid simulator on the ground-truth SOM, a range sensor, a mapper and policies."""
