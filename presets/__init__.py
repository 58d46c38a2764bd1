"""The rigs and campaigns that ship with helixlab: package data, read by `app.presets`."""
