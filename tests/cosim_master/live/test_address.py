"""``--live [HOST:]PORT``: loopback unless a host is given, a free port unless one is."""

from __future__ import annotations

import socket

import pytest

from cosim_master.errors import ScenarioError
from cosim_master.live.address import bind_listener, page_url, parse_address


@pytest.mark.parametrize(("text", "expected"), [
    (None, ("127.0.0.1", 0)), ("", ("127.0.0.1", 0)), ("8050", ("127.0.0.1", 8050)),
    ("0", ("127.0.0.1", 0)), ("0.0.0.0:8050", ("0.0.0.0", 8050)),
    ("localhost:9000", ("localhost", 9000)), ("[::1]:8050", ("::1", 8050)),
], ids=["none", "empty", "port", "free-port", "every-interface", "name", "ipv6"])
def test_addresses(text: str | None, expected: tuple[str, int]) -> None:
    assert parse_address(text) == expected


@pytest.mark.parametrize("text", ["abc", "host:port", "70000", "-1", ":8050"],
                         ids=["word", "named-port", "too-large", "negative", "no-host"])
def test_bad_addresses_say_what_was_expected(text: str) -> None:
    with pytest.raises(ScenarioError, match=r"--live .*expected \[HOST:\]PORT"):
        parse_address(text)


def test_a_free_port_on_loopback_and_the_url_carries_the_token() -> None:
    sock = bind_listener(*parse_address(None))
    try:
        host, port = sock.getsockname()
        assert host == "127.0.0.1" and port > 0
        assert page_url(sock, "abc") == f"http://127.0.0.1:{port}/?token=abc"
    finally:
        sock.close()


def test_a_port_in_use_is_refused_in_one_line() -> None:
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    try:
        with pytest.raises(ScenarioError, match=f"--live 127.0.0.1:{port}: cannot listen there"):
            bind_listener("127.0.0.1", port)
    finally:
        taken.close()
