"""Reports of long runs in bounded memory (audit finding: a 3-hour run's report took 1.4 GB,
5 GB projected for 10 hours): the table read a row at a time into the columns a report uses,
a stated cap beyond which a run is refused up front, and plots of at most a few thousand
points a line that keep the data's band."""

import tracemalloc

import numpy as np
import pytest

from app.bench import report as synthetic
from app.report import plots, table
from app.report.table import load_run


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    directory = tmp_path_factory.mktemp("long") / "run"
    directory.mkdir()
    synthetic._write_run(directory, minutes=3)  # 5 400 frames at 30 fps
    return directory


def test_a_table_is_read_in_a_few_hundred_bytes_a_frame(run):
    """Rows as dictionaries of strings took ~2.5 KB a frame; columns of floats take 8 bytes
    a value."""
    tracemalloc.start()
    loaded = load_run(run)
    peak_bytes = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert len(loaded) == 5_400
    assert peak_bytes / len(loaded) < 600


def test_a_run_over_the_cap_is_refused_before_it_is_read(run, monkeypatch):
    monkeypatch.setattr(table, "MAX_FRAMES", 5_399)
    with pytest.raises(ValueError, match="has 5400 rows; a report reads at most 5399 frames"):
        load_run(run)


def test_a_long_line_is_drawn_as_its_band_in_bounded_points():
    time_s = np.arange(1_000_000) / 143
    wobble = np.sin(2 * np.pi * 2.0 * time_s)  # the helix's 2 Hz wobble
    wobble[500] = np.nan  # a frame not found
    drawn_t, drawn = plots._envelope(time_s, wobble)
    assert len(drawn) <= plots.PLOTTED_POINTS
    assert np.nanmax(drawn) == pytest.approx(1.0, abs=1e-3)  # the band kept, not aliased away
    assert np.nanmin(drawn) == pytest.approx(-1.0, abs=1e-3)
    assert np.all(np.diff(drawn_t) >= 0)
    short_t, short = plots._envelope(time_s[:100], wobble[:100])  # short lines drawn whole
    assert np.array_equal(short_t, time_s[:100])
    assert np.array_equal(short, wobble[:100], equal_nan=True)
