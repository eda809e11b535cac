"""Braking regression suites: case files, pass criteria, the runner, baselines, JUnit, a pytest plugin."""
