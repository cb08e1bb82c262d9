"""Tactile sensors behind one reading type: the soft bubble, the GelSight Mini, their simulations."""

from tactile.reading import KNOWN_SENSORS, ReadingQuality, TactileReading

__all__ = ["KNOWN_SENSORS", "ReadingQuality", "TactileReading"]
