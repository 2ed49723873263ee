"""Figures that reproduce the paper's plots (matplotlib, imported lazily: extra [plots])."""
