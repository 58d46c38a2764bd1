"""The supervisor: a small process that starts the server, listens to its heartbeat, and makes
the outputs safe through its own connections when the server dies or hangs."""
