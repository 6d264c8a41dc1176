"""Benchmarks (`python -m bearing_as_sim.bench SUITE`): measured figures, targets reported, never asserted."""
