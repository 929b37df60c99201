"""Benchmarks (``make bench``): law, simulator, control loop, recorder and analysis.

Every figure is a median with its interquartile range, next to a baseline measured in the
same run, and the ratio between them. Results go to ``BENCHMARKS.md``.
"""

__all__: list[str] = []
