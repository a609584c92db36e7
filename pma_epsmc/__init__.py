"""pma_epsmc: extended proxy-based sliding mode control of a pneumatic muscle actuator."""

__version__ = "0.1.0"
