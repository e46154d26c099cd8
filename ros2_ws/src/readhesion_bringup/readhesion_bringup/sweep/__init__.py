"""The sweep engine: specs, one row on a worker, the Dask run, the results table, the report."""
