"""clutchjudder."""
