"""What a survey writes and reads back: runs.csv, summary.json, failures.json, the terminal table,
comparisons."""
