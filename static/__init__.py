"""Static assets served or shown by the app (help text, screenshot)."""
