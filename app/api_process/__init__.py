"""The API's process: REST, WebSockets, the panel, `/docs`, reports and run files (FastAPI on
uvicorn). It never imports the twin or an instrument: it reaches the rig's process over the
rig's socket (`app.protocol`)."""
