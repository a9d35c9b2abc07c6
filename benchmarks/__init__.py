"""Benchmarks: each script prints one JSON document (see README)."""
