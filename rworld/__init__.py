"""rworld: the world model of a robot workcell, calibrated from touch measurements."""

__version__ = "0.1.0"
