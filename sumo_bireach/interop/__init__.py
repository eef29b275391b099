"""Exports to other tools' formats (the CommonRoad scenario format)."""
