"""Benchmarks: each stage beside its peers, and the combined report of ``spinevtk bench``."""
