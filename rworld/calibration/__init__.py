"""Calibration: frames from measured features, auxiliary-frame conditions, the fixture solver."""
