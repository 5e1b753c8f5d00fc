"""Micro-benchmarks of Berth's per-step hot path (run with ``python -m benchmarks.<name>``)."""
