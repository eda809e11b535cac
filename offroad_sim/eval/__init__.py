"""Evaluation: episode runner, benchmarks, plots and reports."""
