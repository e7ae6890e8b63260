"""Benchmarks behind ``smc-stewart bench``: the thesis experiments and the real-time rate."""
