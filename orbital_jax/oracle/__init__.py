"""The exact shortest-path oracle: the tangent graph in NumPy (the reference) and its lazy A* compiled with
Numba, over batches."""
