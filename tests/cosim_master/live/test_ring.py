"""The shared-memory ring: every row comes out as it went in, or is counted as dropped."""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np
import pytest

from cosim_master.live.ring import RingReader, RingWriter, create_ring_file

WIDTH = 9


@pytest.fixture
def ring() -> Iterator[tuple[RingWriter, RingReader]]:
    fd = create_ring_file(8 * (24 + 1000 * WIDTH))  # header + probes + 1000 rows
    writer, reader = RingWriter(fd), RingReader(fd)
    assert writer.configure(WIDTH) == 1000
    reader.configure(WIDTH)
    yield writer, reader
    writer.close()
    reader.close()
    os.close(fd)


def _blocks(sizes: list[int], seed: int = 1) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.standard_normal((n, WIDTH)) for n in sizes]


def test_rows_come_out_in_order_across_the_wrap(ring: tuple[RingWriter, RingReader]) -> None:
    writer, reader = ring
    blocks = _blocks([300, 450, 1, 999, 250, 1000, 7])
    got = []
    for block in blocks:  # read after every block: the reader keeps up
        writer.write(block)
        got.append(reader.read())
    np.testing.assert_array_equal(np.concatenate(got), np.concatenate(blocks))
    assert reader.dropped == 0


def test_a_reader_that_falls_behind_gets_the_newest_rows_and_counts_the_rest(
        ring: tuple[RingWriter, RingReader]) -> None:
    writer, reader = ring
    blocks = _blocks([400, 400, 400, 400])
    for block in blocks:
        writer.write(block)  # nobody reads: the writer never waits
    got = reader.read()
    np.testing.assert_array_equal(got, np.concatenate(blocks)[-1000:])
    assert reader.dropped == 600
    assert reader.read().shape == (0, WIDTH)


def test_a_block_larger_than_the_ring_keeps_its_tail(ring: tuple[RingWriter, RingReader]) -> None:
    writer, reader = ring
    (block,) = _blocks([2500])
    writer.write(block)
    np.testing.assert_array_equal(reader.read(), block[-1000:])
    assert reader.dropped == 1500


def test_probes_are_shared(ring: tuple[RingWriter, RingReader]) -> None:
    writer, reader = ring
    writer.probes[:3] = (1.5, 2.0, 7.0)
    np.testing.assert_array_equal(reader.probes[:3], (1.5, 2.0, 7.0))


def test_a_run_faster_than_the_budget_is_thinned_by_whole_blocks_and_counted() -> None:
    """The compiled kernel records millions of rows a second: the view takes its budget."""
    import time

    fd = create_ring_file(8 * (24 + 1000 * WIDTH))
    writer, reader = RingWriter(fd, budget=250.0), RingReader(fd)  # 250 rows per second
    writer.configure(WIDTH)
    reader.configure(WIDTH)
    try:
        first, second, third = _blocks([200, 200, 200])
        writer.write(first)  # within the first second's allowance
        writer.write(second)  # 400 > 250: left out at once
        got = reader.read()
        np.testing.assert_array_equal(got, first)
        assert reader.thinned == 200 and reader.dropped == 0
        time.sleep(1.0)  # the allowance fills again
        writer.write(third)
        np.testing.assert_array_equal(reader.read(), third)
        assert reader.thinned == 200
    finally:
        writer.close()
        reader.close()
        os.close(fd)
