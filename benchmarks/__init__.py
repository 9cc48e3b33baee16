"""Speed and quality benchmarks: `make bench` (python -m benchmarks) prints their figures."""
