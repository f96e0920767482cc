"""Data files shipped with the simulator (golden signature table)."""
