"""sphfsi package."""
