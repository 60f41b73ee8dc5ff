"""Baselines and peers of the comparison: CAPF, the centralised MPC, ORCA (pyrvo) and a CBF safety filter."""
