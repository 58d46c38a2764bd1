"""A simulated NI-DAQmx device behind nidaqmx's gRPC interface: `device` (the driver's state and
its time), `server` (the NiDAQmx gRPC service over it), `feed` (its outputs into the amplifier
model and the twin)."""
