"""Running a command: plans and chunks over processes, checkpoints for --resume, jax.distributed, the
compile cache."""
