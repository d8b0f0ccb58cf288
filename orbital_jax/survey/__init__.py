"""The survey: the mode catalogue, the compiled batch engine, candidate lists, and statistics."""
