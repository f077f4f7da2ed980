"""Captures: the lattice of camera poses, ray-cast depth + semantic views, and voting into the grid."""
