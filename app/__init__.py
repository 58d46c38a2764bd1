"""helixlab: everything that decides — configuration, engine, API, CLI."""
