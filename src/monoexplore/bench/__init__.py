"""Benchmarks: small library functions that time one component on this machine and write
their figures as JSON (each behind a ``monoexplore bench ...`` CLI command)."""
