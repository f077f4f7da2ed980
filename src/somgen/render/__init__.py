"""PNG renders of SOMs, variants with their diffs, and agent trajectories."""
