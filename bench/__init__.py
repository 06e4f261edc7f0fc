"""Benchmarks of the objecttracker pipeline (run as modules, e.g. ``python -m bench.pipeline_fps``)."""
