"""`make bench`: what helixlab measures of itself, printed as JSON (`app.bench.suite`)."""
