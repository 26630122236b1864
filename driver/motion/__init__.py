"""Reference trajectories: circle tests, line/arc paths with feed limits, G-code."""
