"""Experiments: sweeps of trials on a transactional store, their results and figures.

* :mod:`.sweep`: sweep specs, their trials and the process pool or Ray that runs them;
* :mod:`.store`: the results store (``DIR/results.sqlite``), resumable and shared;
* :mod:`.results`: the results table's columns, reading and writing it as CSV or Parquet;
* :mod:`.metrics`: how well a learned model matches the truth, and success rates with
  their intervals and tests;
* :mod:`.plots`: the paper's figures from a sweep's results (``mirl plot DIR``).
"""
