"""Pictures: trajectories, the paper's figures, survey plots, animations (matplotlib, imported only where a
picture is drawn)."""
