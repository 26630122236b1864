"""What a Foxglove viewer is given: the layouts (layouts) and a viewer that stalls, for tests and
the live benchmark (stalled)."""
