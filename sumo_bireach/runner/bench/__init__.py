"""``sumo-bireach bench``: timings that print their numbers (plan() calls, searches, sweeps)."""
