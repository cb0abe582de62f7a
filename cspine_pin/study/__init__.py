"""Work on many trials or subjects: batch on Dask, benchmarks, synthetic subjects, the demo, strength."""
