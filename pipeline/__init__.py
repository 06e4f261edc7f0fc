"""The pipeline core: configuration, the delayed-real-time buffer, threads and regimes."""
