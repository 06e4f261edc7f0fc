"""The leaf layer: errors and result types that every other layer may import."""
