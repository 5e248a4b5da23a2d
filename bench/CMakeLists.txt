# Benchmarks: print tables; never run as tests (docs/benchmarks.md).
