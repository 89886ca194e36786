"""Figures: particle surfaces, off-screen pyvista renders, matplotlib charts."""
