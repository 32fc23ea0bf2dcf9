"""Headless session core: the per-step pipeline, its parameters, commands, snapshots and the
real-time runner (no viser, no rerun).
"""
