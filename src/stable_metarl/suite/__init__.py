"""The benchmark suite: methods x environments x seeds, resumable, aggregated into RESULTS.md."""
