"""Output writers: one NetCDF schema for every backend."""
