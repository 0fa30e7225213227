"""diffbot-mj, the MuJoCo side."""

__version__ = "0.1.0"
