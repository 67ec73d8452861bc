"""ProgressObserver: a bar on a terminal, sparse log lines elsewhere, silence when quiet."""

from __future__ import annotations

import io
import re

import numpy as np

from cosim_master.observers import ProgressObserver

from .support import feed, make_info, raster_rows, status_for


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def rows_for(info):
    return raster_rows(info, lambda x, y: 0.0 * x)


def test_log_lines_every_tenth_when_not_a_terminal(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    rows = rows_for(info)
    stream = io.StringIO()
    feed(ProgressObserver(stream=stream), info, rows, block_size=50)  # ~40 blocks
    lines = stream.getvalue().splitlines()
    percents = [int(m.group(1)) for m in map(re.compile(r": +(\d+) % ").search, lines) if m]
    assert len(percents) == 10  # one per 10 %, not one per block
    assert percents == sorted(percents) and percents[-1] == 100
    lines_done = re.search(r"\((\d+) of ([\d.]+) lines\)", lines[-2])
    assert int(lines_done.group(1)) == int(info.tau_end / info.line_period)
    assert float(lines_done.group(2)) == info.tau_end / info.line_period
    assert lines[-1].startswith("synthetic: scan complete after")


def test_bar_on_a_terminal_counts_lines(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    rows = rows_for(info)
    stream = Terminal()
    observer = ProgressObserver(stream=stream)
    observer.simulation_initialized(info)
    half = len(rows) // 2
    observer.block_complete(rows[:half])
    expected = int(rows[half - 1, 1] // info.line_period)
    assert observer._bar.n == expected
    observer.block_complete(rows[half:])
    assert observer._bar.n == int(info.tau_end / info.line_period)
    observer.finished(status_for(rows))
    text = stream.getvalue()
    assert "lines" in text and "|" in text
    assert "100%" in text and "19.5/19.5 lines" in text  # 19.5 line periods in all
    assert text.rstrip().splitlines()[-1].startswith("synthetic: scan complete")


def test_quiet_writes_nothing(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    for stream in (io.StringIO(), Terminal()):
        feed(ProgressObserver(stream=stream, quiet=True), info, rows_for(info))
        assert stream.getvalue() == ""


def test_failure_is_said(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    rows = rows_for(info)[:100]
    stream = io.StringIO()
    feed(ProgressObserver(stream=stream), info, rows,
         status=status_for(rows, ok=False, reason="plant: e_z is NaN"))
    assert "FAILED: plant: e_z is NaN" in stream.getvalue()


def test_nan_tau_is_skipped(tmp_path):
    info = make_info(tmp_path, n_lines=20)
    block = rows_for(info)[:10]
    block[-1, 1] = np.nan
    stream = io.StringIO()
    observer = ProgressObserver(stream=stream)
    observer.simulation_initialized(info)
    observer.block_complete(block)
    assert stream.getvalue() == ""


def test_unknown_length_counts_lines_without_a_total(tmp_path):
    info = make_info(tmp_path, n_lines=20, tau_end=float("nan"))
    rows = rows_for(make_info(tmp_path, n_lines=20))
    stream, terminal = io.StringIO(), Terminal()
    feed(ProgressObserver(stream=stream), info, rows, block_size=100,
         status=status_for(rows, reason="stop time reached"))
    assert stream.getvalue().splitlines() == [
        f"synthetic: stop time reached after {len(rows)} steps "
        f"(t = {rows[-1, 0]:.6g} s, tau = {rows[-1, 1]:.6g} s, 2.00 s wall)"]
    observer = ProgressObserver(stream=terminal)
    feed(observer, info, rows, status=status_for(rows, reason="stop time reached"))
    assert "19 lines" in terminal.getvalue()
