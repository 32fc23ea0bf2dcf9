"""Developer tools on top of everything: bench, soak, screenshot, websocket client."""
