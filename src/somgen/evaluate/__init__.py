"""Evaluation: the paper's change-detection metrics, rewards, tables and curves."""
