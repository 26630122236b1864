"""Offline analysis of runs: path metrics, the ISO 230-4 circular test, reports and plots, replay, export."""
