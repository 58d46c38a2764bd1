"""The server around the loop: the service that owns the engine thread, the API, recording
and the run catalog, campaigns, and the Python client of the API."""
