"""Tactile sensors behind one reading type: the soft bubble, the GelSight Mini, their simulations."""

from tactile.reading import KNOWN_SENSORS, TactileReading

__all__ = ["KNOWN_SENSORS", "TactileReading"]
