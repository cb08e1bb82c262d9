"""The paper's experiments: methods as student configurations, cached table cells, the tables."""
