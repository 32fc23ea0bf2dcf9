"""The access token in front of viser (app/web/access.py): the gate's decisions, a real server
bound to 0.0.0.0 refusing the page and the websocket without the token (403, no client
registered), and the headless browser connecting with it. Servers bind 0.0.0.0 on a port the
OS picks; every connection goes to 127.0.0.1."""

from __future__ import annotations

import asyncio
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import viser
from conftest import FastParams
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect as ws_open

from cocarry.app.tools.wsclient import ViserClient, connect, wait_until
from cocarry.app.web.access import (
    CHECKED_VISER,
    AccessGate,
    guarded_viser_server,
    new_token,
    validate_token,
)
from cocarry.app.web.demo import RunningDemo

TOKEN = "test-token-0123456789"
SUBPROTOCOL: Any = f"viser-v{viser.__version__}"


def _get(port: int, path: str = "/", cookie: str | None = None) -> tuple[int, str, str | None]:
    """HTTP GET on 127.0.0.1: (status, body's first 200 characters, Set-Cookie)."""
    request = urllib.request.Request(f"http://127.0.0.1:{port}{path}")
    if cookie is not None:
        request.add_header("Cookie", cookie)
    try:
        with urllib.request.urlopen(request, timeout=20) as response:
            body = response.read(200).decode("utf-8", "replace")
            return response.status, body, response.headers.get("Set-Cookie")
    except urllib.error.HTTPError as error:
        return error.code, error.read(200).decode("utf-8", "replace"), None


def _refused_status(url: str, **kwargs: Any) -> int:
    """Open a websocket that must be refused; the HTTP status of the refusal."""
    with pytest.raises(InvalidStatus) as refused:
        ws_open(url, subprotocols=[SUBPROTOCOL], open_timeout=20, **kwargs).close()
    return refused.value.response.status_code


# ------------------------------------------------------------------------ decisions (pure)
def test_the_gate_accepts_the_token_in_the_query_or_its_ports_cookie_only() -> None:
    gate = AccessGate(TOKEN)
    name = AccessGate.cookie_name(8080)
    allowed = gate.decide(f"/?token={TOKEN}", 8080)
    assert allowed.allowed and allowed.set_cookie
    by_cookie = gate.decide("/", 8080, cookies=[f"other=1; {name}={TOKEN}"])
    assert by_cookie.allowed and not by_cookie.set_cookie
    refused = [
        gate.decide("/", 8080),
        gate.decide("/?token=", 8080),
        gate.decide(f"/?token={TOKEN[:-1]}", 8080),
        gate.decide(f"/?token={TOKEN}x", 8080),
        gate.decide("/", 8080, cookies=[f"{AccessGate.cookie_name(8081)}={TOKEN}"]),
        gate.decide("/", 8080, cookies=[f"{name}=wrong", "garbage;;="]),
        gate.decide(f"/?tok={TOKEN}", 8080),
    ]
    assert not any(v.allowed for v in refused), refused
    assert "needs its access token" in refused[0].reason and TOKEN not in refused[0].reason


def test_a_websocket_from_another_origin_is_refused_even_with_the_cookie() -> None:
    gate = AccessGate(TOKEN)
    cookies = [f"{AccessGate.cookie_name(8080)}={TOKEN}"]
    same = gate.decide("/", 8080, cookies, upgrade=True, origin="http://10.0.0.5:8080",
                       host="10.0.0.5:8080")  # fmt: skip
    assert same.allowed
    for origin in ("http://evil.example", "http://10.0.0.5:9090", "null"):
        verdict = gate.decide("/", 8080, cookies, upgrade=True, origin=origin,
                              host="10.0.0.5:8080")  # fmt: skip
        assert not verdict.allowed and "another origin" in verdict.reason, origin
    # No Origin (a non-browser client): the token decides.
    assert gate.decide("/", 8080, cookies, upgrade=True, host="10.0.0.5:8080").allowed


def test_tokens_are_random_and_validated_without_echoing_them() -> None:
    tokens = {new_token() for _ in range(20)}
    assert len(tokens) == 20 and all(validate_token(t) == t for t in tokens)
    assert all(len(t) >= 32 for t in tokens)
    for bad in ("", "short", "has space in it", "x" * 257, "semi;colon-token", 'quote"token1'):
        with pytest.raises(ValueError, match=r"token must be 8 to 256 characters") as error:
            validate_token(bad)
        assert bad not in str(error.value) or bad == "", bad
        with pytest.raises(ValueError):
            AccessGate(bad)


def test_the_adapter_fails_closed_when_viser_builds_its_server_another_way(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A viser whose server does not go through websockets' ``serve`` as 1.1.1's does: the
    adapter stops the server and raises, it never returns it unguarded."""
    stopped: list[bool] = []

    class _Infra:
        _background_event_loop = asyncio.new_event_loop()

    class _OtherViser:
        def __init__(self, **_kwargs: Any) -> None:
            self._websock_server = _Infra()

        def stop(self) -> None:
            stopped.append(True)

    monkeypatch.setattr(viser, "ViserServer", _OtherViser)
    try:
        with pytest.raises(RuntimeError, match=f"checked against viser {CHECKED_VISER}"):
            guarded_viser_server("0.0.0.0", 0, AccessGate(TOKEN))
    finally:
        _Infra._background_event_loop.close()
    assert stopped == [True]


def test_the_installed_viser_is_the_checked_one() -> None:
    """The adapter reads viser's internals: a new viser needs the adapter re-read (and
    CHECKED_VISER updated) before it is trusted."""
    assert viser.__version__ == CHECKED_VISER


# ------------------------------------------------------------------------ a real server
@pytest.fixture
def guarded() -> Iterator[viser.ViserServer]:
    server = guarded_viser_server("0.0.0.0", 0, AccessGate(TOKEN), verbose=False)
    yield server
    server.stop()


def test_the_page_needs_the_token_and_sets_its_cookie(guarded: viser.ViserServer) -> None:
    port = int(guarded.get_port())
    status, body, _ = _get(port, "/")
    assert status == 403 and "needs its access token" in body
    assert _get(port, "/?token=wrong-token-000")[0] == 403
    assert _get(port, "/index.html")[0] == 403
    status, body, cookie = _get(port, f"/?token={TOKEN}")
    assert status == 200 and "<html" in body.lower()
    assert cookie is not None and cookie.startswith(f"{AccessGate.cookie_name(port)}={TOKEN};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    assert _get(port, "/", cookie=cookie.split(";")[0])[0] == 200  # a reload without the query


def test_a_raw_client_without_the_token_gets_403_and_no_client_is_registered(
    guarded: viser.ViserServer,
) -> None:
    port = int(guarded.get_port())
    with pytest.raises(InvalidStatus) as refused:
        ViserClient(port)
    assert refused.value.response.status_code == 403
    assert _refused_status(f"ws://127.0.0.1:{port}/?token=not-the-token") == 403
    cookie = f"{AccessGate.cookie_name(port)}={TOKEN}"
    assert _refused_status(
        f"ws://127.0.0.1:{port}",
        additional_headers={"Cookie": cookie},
        origin="http://evil.example",  # type: ignore[arg-type]
    ) == 403  # fmt: skip
    assert guarded.get_clients() == {}
    client = connect(guarded, token=TOKEN)  # registered, initial state received
    try:
        assert len(guarded.get_clients()) == 1
    finally:
        client.close()
    wait_until(lambda: guarded.get_clients() == {}, what="the client to go")
    with ws_open(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=20,
                 additional_headers={"Cookie": cookie}) as by_cookie:  # fmt: skip
        assert by_cookie.response is not None and by_cookie.response.status_code == 101


def test_an_unguarded_server_is_plain_viser() -> None:
    server = guarded_viser_server("127.0.0.1", 0, None, verbose=False)
    try:
        assert _get(int(server.get_port()), "/")[0] == 200
    finally:
        server.stop()


# ------------------------------------------------------------------------ the browser
@pytest.mark.browser
def test_the_browser_connects_with_the_token_and_not_without(
    chromium: str, make_demo: Callable[..., RunningDemo], fast_params: FastParams
) -> None:
    """The demo on 0.0.0.0: the page opened with the printed URL (127.0.0.1, ``?token=``)
    loads and its websocket, opened by viser's JS without the query, gets in through the cookie
    (a registered client); a fresh browser on the URL without the token gets 403 and no
    client; in the authorised browser, a reload without the query connects again."""
    from playwright.sync_api import sync_playwright

    from cocarry.app.tools.screenshot import launch_chromium

    demo = make_demo(host="0.0.0.0", params=fast_params(object="rigid"), speed=0.25)
    assert demo.token is not None and demo.url.startswith("http://127.0.0.1:")
    bare = f"http://127.0.0.1:{demo.port}/"
    assert demo.url == f"{bare}?token={demo.token}"
    with sync_playwright() as p:
        browser = launch_chromium(p, chromium)
        try:
            stranger = browser.new_context().new_page()
            response = stranger.goto(bare, wait_until="load")
            assert response is not None and response.status == 403
            assert "needs its access token" in stranger.content()
            assert demo.server.get_clients() == {}

            page = browser.new_context().new_page()
            response = page.goto(demo.url, wait_until="load")
            assert response is not None and response.status == 200
            wait_until(lambda: len(demo.server.get_clients()) == 1, 90.0,
                       "the browser with the token to register")  # fmt: skip
            first = set(demo.server.get_clients())
            page.goto(bare, wait_until="load")  # same context: the cookie
            wait_until(lambda: set(demo.server.get_clients()) - first, 90.0,
                       "the reloaded page to register")  # fmt: skip
            assert stranger.goto(bare, wait_until="load").status == 403  # type: ignore[union-attr]
        finally:
            browser.close()
