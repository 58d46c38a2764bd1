"""Campaigns: what one is (`spec`), how it reaches the engine (`links`), how it runs (`runner`)."""
