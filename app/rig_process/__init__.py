"""The rig's process: the engine thread and the instruments it owns, the recorder, the
catalog's writes, the campaign runner, the operator lock and the supervisor's heartbeat. It
listens on no TCP port: clients reach it over its Unix socket (`app.protocol`)."""
