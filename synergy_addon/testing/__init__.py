"""Generated data for tests, benchmarks and samples (every product of it says it is generated)."""
