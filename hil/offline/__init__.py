"""Offline simulations: integrator chains, disturbances, the PA10 arm, the comparison, Polyakov tuning."""
