"""Running planners on scenarios, a package per job: episode, sweep, analysis, bench."""
