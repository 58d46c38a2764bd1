"""Sweeps: one campaign run in virtual time at every point of a design of rig parameters, each
point a Dask task (`helixlab sweep FILE`): `design` (the sweep file and its points), `point`
(one point, run in a worker), `store` (finished points, content-addressed, and the table),
`cluster` (Dask), `plots`."""
