"""Offline simulations: integrator chains, the PA10 arm, the comparison (Fig. 1), the time-scale tuning."""
