"""MJCF models shipped with mjxsweep (data files; see mjxsweep.model for loading)."""
