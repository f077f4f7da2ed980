"""Manipulation: objects as connected components and the paper's No-Op/Removal/Displacement/Overlap-Removal rules."""
