"""Command-line front ends over orbital_jax (no simulation logic lives here)."""
