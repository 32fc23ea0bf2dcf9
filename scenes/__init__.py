"""MuJoCo worlds for cocarry: the Kairos-like robot, the human hand and the carried objects."""
