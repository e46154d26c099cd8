"""Scenarios, the graph planner and runner, the driver stage and the readhesion command line."""
