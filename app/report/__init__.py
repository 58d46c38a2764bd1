"""From runs to results: a run's (or a campaign's) numbers, plots and force estimate, written
as report.json, PNGs and one self-contained report.html (`helixlab report`, and
`GET /runs/{id}/report` for the panel)."""
