"""Efficiency benchmarking (paper Table 3 and its resolution-growth figure).

:mod:`frsnet.bench.profile` measures parameters, FLOPs, peak memory and latency per model and input
size, one child process per case; :mod:`frsnet.bench.report` turns its report into ratios and the
JSON / Markdown / PNG files; :mod:`frsnet.bench.train_speed` measures training pairs/s. They are
imported on use (not here) so that ``python -m frsnet.bench.profile`` runs its per-case child cleanly.
"""
