"""Simulation: the quadrotor model with its geometric controller, and flights of plans."""
