"""One scenario faced by one planner: the loop that gives its result row and steps; ``run``."""
