"""Scenes: labelled triangle meshes in the world frame, their loaders, floors and navigable area."""
