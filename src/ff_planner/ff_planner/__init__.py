"""Optimal initial configuration of a free-floating chaser (paper section 5)."""
