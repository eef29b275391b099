"""Planners: the contract (``base``), the registry of names (``registry``), the machinery they
share (``shared/``), and one module per planner, which imports only ``base`` and ``shared``."""
