"""An access token in front of a viser server: the page and its websocket need it.

viser has no authentication hook. Its ``WebsockServer`` hands one ``process_request`` callback
to ``websockets.asyncio.server.serve``: it answers the page's HTTP requests and lets websocket
upgrades through (``None``). :func:`guarded_viser_server` wraps that callback with an
:class:`AccessGate` while it constructs the server, so the gate is in place before the port
listens; it then checks that the gate reached this server's own ``serve`` call and refuses to
return an unguarded server otherwise (a viser whose internals moved fails loudly, never open).
Checked against viser :data:`CHECKED_VISER` (``viser/infra/_infra.py``,
``WebsockServer._background_worker``) with websockets 16.

The gate accepts a request that carries the token in its query (``?token=...``) or in the
per-port cookie it sets on every response to such a request. viser's page builds its websocket
URL from ``window.location`` without the query string, so the browser authorises its
websocket with that cookie (``HttpOnly; SameSite=Strict``); a raw client passes the query.
A websocket upgrade whose ``Origin`` names another host or port is refused as well, so a page
served elsewhere cannot use a browser's cookie. Everything else gets 403 before viser sees a
connection: no client is registered. See ``docs/exposing.md``.
"""

from __future__ import annotations

import asyncio
import dataclasses
import hmac
import re
import secrets
import threading
from collections.abc import Callable, Iterable
from typing import Any
from urllib.parse import parse_qs, urlsplit

import viser
import websockets.asyncio.server
from websockets.asyncio.server import ServerConnection
from websockets.http11 import Request, Response

__all__ = [
    "CHECKED_VISER",
    "TOKEN_PARAM",
    "AccessGate",
    "Verdict",
    "guarded_viser_server",
    "new_token",
    "validate_token",
]

CHECKED_VISER = "1.1.1"
"""The viser version whose request handling the adapter was read and tested against."""

TOKEN_PARAM = "token"
"""Name of the query parameter that carries the token."""

_TOKEN_RE = re.compile(r"[A-Za-z0-9._~-]{8,256}")
_TOKEN_RULE = "8 to 256 characters from A-Z a-z 0-9 . _ ~ -"

ProcessRequest = Callable[[ServerConnection, Request], "Response | None"]


def new_token() -> str:
    """A random per-run token: 32 URL-safe characters (192 bits)."""
    return secrets.token_urlsafe(24)


def validate_token(token: str) -> str:
    """Return ``token`` if it can be used as an access token.

    Raises:
        ValueError: One line saying the rule (the token itself is not repeated).
    """
    if not isinstance(token, str) or _TOKEN_RE.fullmatch(token) is None:
        size = f"{len(token)} characters" if isinstance(token, str) else type(token).__name__
        raise ValueError(f"token must be {_TOKEN_RULE}, got {size}")
    return token


@dataclasses.dataclass(frozen=True)
class Verdict:
    """What the gate decided for one request."""

    allowed: bool
    reason: str
    """Why (for a refusal: the body of the 403 answer)."""
    set_cookie: bool = False
    """The token came in the query: the answer sets the cookie, so the page's websocket (and a
    reload without the query) is authorised too."""


def _cookies(headers: Iterable[str]) -> dict[str, str]:
    """Name -> value of every ``Cookie`` header's pairs (malformed pairs skipped)."""
    out: dict[str, str] = {}
    for header in headers:
        for pair in header.split(";"):
            name, sep, value = pair.strip().partition("=")
            if sep:
                out.setdefault(name, value.strip('"'))
    return out


@dataclasses.dataclass(frozen=True)
class AccessGate:
    """Requires ``token`` on every HTTP request and websocket upgrade.

    Args:
        token: The access token (:func:`validate_token`'s rule).
    """

    token: str

    def __post_init__(self) -> None:
        validate_token(self.token)

    @staticmethod
    def cookie_name(port: int) -> str:
        """The cookie for the server on ``port``: browsers share cookies across the ports of a
        host, so two demos on one machine need different names."""
        return f"cocarry-token-{int(port)}"

    def _matches(self, candidate: str | None) -> bool:
        return candidate is not None and hmac.compare_digest(
            candidate.encode("utf-8", "replace"), self.token.encode()
        )

    def decide(
        self,
        path: str,
        port: int,
        cookies: Iterable[str] = (),
        upgrade: bool = False,
        origin: str | None = None,
        host: str | None = None,
    ) -> Verdict:
        """Decide one request (pure: no I/O).

        Args:
            path: The request target, query included (``/?token=...``).
            port: The server's local port (names the cookie).
            cookies: The request's ``Cookie`` header values.
            upgrade: A websocket upgrade (``Upgrade: websocket``).
            origin: Its ``Origin`` header, None without one (non-browser clients).
            host: Its ``Host`` header.
        """
        if upgrade and origin is not None:
            origin_host = urlsplit(origin).netloc.lower()
            if host is None or origin_host != host.lower():
                return Verdict(False, f"forbidden: websocket from another origin ({origin})")
        by_query = parse_qs(urlsplit(path).query).get(TOKEN_PARAM, [None])[-1]
        if self._matches(by_query):
            return Verdict(True, "token in the query", set_cookie=True)
        if self._matches(_cookies(cookies).get(self.cookie_name(port))):
            return Verdict(True, "token in the cookie")
        return Verdict(
            False,
            "forbidden: this demo needs its access token: open the URL it printed "
            f"(http://HOST:{port}/?{TOKEN_PARAM}=...)",
        )

    def wrap(self, inner: ProcessRequest | None) -> ProcessRequest:
        """A ``process_request`` for websockets' ``serve``: 403 unless :meth:`decide` allows
        the request, else ``inner``'s answer (None: go on with the upgrade), with the cookie
        added where the token came in the query."""

        def process_request(connection: ServerConnection, request: Request) -> Response | None:
            port = int(connection.local_address[1])
            headers = request.headers
            verdict = self.decide(
                request.path,
                port,
                cookies=headers.get_all("Cookie"),
                upgrade=headers.get("Upgrade", "").lower() == "websocket",
                origin=headers.get("Origin"),
                host=headers.get("Host"),
            )
            if not verdict.allowed:
                return connection.respond(403, verdict.reason + "\n")
            response = inner(connection, request) if inner is not None else None
            if response is not None and verdict.set_cookie:
                response.headers["Set-Cookie"] = (
                    f"{self.cookie_name(port)}={self.token}; Path=/; HttpOnly; SameSite=Strict"
                )
            return response

        return process_request


_construct_lock = threading.Lock()


def guarded_viser_server(
    host: str, port: int, gate: AccessGate | None, **kwargs: Any
) -> viser.ViserServer:
    """``viser.ViserServer(host=host, port=port, **kwargs)``, with ``gate`` on its requests.

    While the server is constructed, ``websockets.asyncio.server.serve`` is replaced by a
    wrapper that puts ``gate`` around the ``process_request`` it is given (every port viser
    tries); it is restored before returning. Constructions are serialised by a lock; a server
    built meanwhile by another thread without it would get the gate too (never less).

    Args:
        host: Interface to bind.
        port: TCP port; 0: the OS picks one.
        gate: The gate; None: a plain server.
        **kwargs: Further ``ViserServer`` arguments (``verbose``, ``label``).

    Returns:
        The started ``viser.ViserServer``.

    Raises:
        RuntimeError: The gate did not reach the server's ``serve`` call (a viser other than
            :data:`CHECKED_VISER` that builds its server differently); the server is stopped.
    """
    if gate is None:
        return viser.ViserServer(host=host, port=port, **kwargs)
    module: Any = websockets.asyncio.server
    with _construct_lock:
        original = module.serve
        guarded_loops: list[asyncio.AbstractEventLoop] = []

        def serve(*args: Any, **serve_kwargs: Any) -> Any:
            serve_kwargs["process_request"] = gate.wrap(serve_kwargs.get("process_request"))
            guarded_loops.append(asyncio.get_running_loop())
            return original(*args, **serve_kwargs)

        module.serve = serve
        try:
            server = viser.ViserServer(host=host, port=port, **kwargs)
        finally:
            module.serve = original
    loop = getattr(getattr(server, "_websock_server", None), "_background_event_loop", None)
    if loop is None or not any(loop is guarded for guarded in guarded_loops):
        server.stop()
        raise RuntimeError(
            f"the access token could not be installed in viser {viser.__version__}'s server "
            f"(the adapter was checked against viser {CHECKED_VISER}); refusing to serve "
            f"{host} without it"
        )
    return server
