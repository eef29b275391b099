"""The planning machinery that several planners share (conflict zones, overlap tables and gates,
plan checks, lane visibility, particles, DBSCAN, the desired action, the s-t search); no planner
lives here, so editing a baseline never changes another planner."""
