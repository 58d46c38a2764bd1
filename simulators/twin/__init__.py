"""The physics twin of the rig: one model of the swimmer for every simulated instrument."""
