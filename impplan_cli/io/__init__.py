"""Files to arrays: log formats, profiles, signal extraction, alignment, writers."""
