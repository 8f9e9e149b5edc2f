"""Speed benchmarks of scara-qp: naive baselines, `python -m bench.speed`, the pytest-benchmark
suite (`pytest bench --benchmark-only`) and its CSV export (`python -m bench.export`)."""
