"""w2l-mission: decide when an AUV should surface for a GPS fix (CC-POMCP on real GIS maps)."""

__version__ = "0.1.0"
