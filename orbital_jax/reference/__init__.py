"""Plain engines the compiled code is checked against: the period in plain Python (float64) and the
vectorised NumPy baseline."""
