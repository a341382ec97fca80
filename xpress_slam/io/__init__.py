"""Writers and readers of result files: run folders, trajectory files."""
