"""The loop: one frame is one heartbeat (grab, estimate, command, control, field, coils).

The engine and its state machine, the commands it takes, vision, the control law, field
synthesis, the clock, and what it publishes (telemetry). Nothing here knows about HTTP.
"""
