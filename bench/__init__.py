"""Throughput benchmarks of the hexdoor simulation (run them as ``python -m bench.<name>``)."""
