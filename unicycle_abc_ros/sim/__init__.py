"""Headless closed loop built from core: the plant model, the simulator and its CLI."""
