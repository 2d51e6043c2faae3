"""Benchmarks: the speed/accuracy sweep of every method (`sweep`), the method's Table 1 (`table`)
and the stability cases (`stress`)."""
