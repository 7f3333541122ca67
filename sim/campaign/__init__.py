"""Monte Carlo robustness campaigns: trial draws, a dask.distributed runner writing a Parquet
table, and the summary (``pin-dem montecarlo``)."""
