"""Experiments: the paper's reproduction and parameter sweeps on SQLite (serial, processes or Dask)."""
