"""Sweeps: many runs of the batch simulator over a grid and random samples of machine and run values,
on Dask (spec.py: the TOML spec; runs.py: one batch; engine.py: the cluster and the results;
plots.py: the figures; examples.py: the studies the command ships)."""
