"""Measuring the rig's constants from the rig itself, instead of typing them in."""
