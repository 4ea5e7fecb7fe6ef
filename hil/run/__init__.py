"""One run, the same on every target: the recorder's kernels, the result and its metrics,
the bench's own contract, signal assertions, and the run's MCAP log."""
