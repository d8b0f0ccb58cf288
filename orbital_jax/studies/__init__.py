"""The study commands' designs, tables and plots, made from their surveys' outputs (the commands in
experiments/ parse flags, run the surveys and call these)."""
