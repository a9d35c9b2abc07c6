"""Pose-aware fusion, dot refinement, cell decoding and metrics (issue: closed-loop reading)."""
