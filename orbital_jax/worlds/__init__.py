"""Worlds: the random families, the paper's figure scenarios, and world files."""
