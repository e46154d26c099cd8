"""Offline analysis of recorded runs: bag reading, KPIs, invariants, plots, reports."""
