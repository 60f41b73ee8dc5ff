"""Baselines of the comparison: CAPF and the centralised MPC."""
