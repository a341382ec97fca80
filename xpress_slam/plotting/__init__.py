"""Plots (matplotlib, Agg, no windows): trajectories, errors, curves, written as PNG."""
