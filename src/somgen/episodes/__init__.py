"""Habitat PointNav-v1 episode files for Spot the Difference."""
