"""Dataset collection to Parquet, with parallel runners."""
