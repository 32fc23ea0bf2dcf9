"""cocarry application layer: CLI, headless session loop, viser UI, rerun telemetry, experiments."""
