"""Experiments that run episodes for a figure (Baseline-1); viz draws the records they hand it."""
