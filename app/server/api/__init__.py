"""The HTTP and WebSocket API (FastAPI): it talks to the engine only by commands and snapshots."""
