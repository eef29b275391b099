"""Many episodes, in parallel and resumable: the sweep, its executors, progress and runs.csv."""
