"""The layer everything stands on: pytrees and parameters, finite arithmetic at singular points, float32
trigonometry, trace counts, float formatting. Imports nothing of the package."""
