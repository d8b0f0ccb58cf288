"""The simulator: moving obstacles, noise and sensing range, metrics, and the step and rollout that run a
planner (lax.scan)."""
