"""Radar image processing: polar/Cartesian conversion and point extraction (pure functions)."""
