"""Berth: co-simulation of autonomous docking for surface vessels."""
