"""Figures from results files: each draws into a matplotlib Figure it is given or makes; no backend is set at import."""
