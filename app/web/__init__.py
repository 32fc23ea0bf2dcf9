"""The viser web shell: the demo server, its panel, scene overlays and the rerun panel."""
