"""Running planners on scenarios, by job: episode, sweep, analysis, bench, experiments."""
