"""Benchmarks: each ``bench_*.py`` module exposes ``run(quick: bool) -> dict``.

``clearmon bench`` runs them all, prints a table and writes ``bench/results.json``. Every
figure is reported beside a baseline measured in the same run, as a ratio.
"""
