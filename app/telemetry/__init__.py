"""Rerun telemetry: blueprint, live streaming, recordings, the served web viewer."""
