"""Benchmarks of the trajectory planners: ``python -m bench.run [--quick] [--out FILE]``."""
