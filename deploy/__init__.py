"""What a lab PC needs to run helixlab as a service: the systemd unit (package data, written
by `helixlab install-service`)."""
