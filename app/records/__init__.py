"""The record of the rig's work: each run's directory written as it happens (video, telemetry,
events, header), the SQLite catalog that indexes runs and the campaign queue, the data disk's
room, and what a crash left behind. Written by the rig's process (and by `campaign run
--record`); read by the API's, the supervisor's and the reports."""
