"""The fleet dashboard and its JSON API (FastAPI; ``kinrel serve`` runs it with uvicorn).

Pages: ``/`` (the fleet table, most urgent first) and ``/robots/{serial}`` (R(t), σ(t) with
calibration resets, failures and the MCF). JSON: ``GET /api/fleet``, ``GET /api/robots/{serial}``,
``GET /api/mcf``; ``POST /api/robots/{serial}/checks`` and ``POST /api/robots/{serial}/failures``
store one check or failure (the fields of the import files, as a JSON object).

Safety: writes need ``Authorization: Bearer <token>`` with the token given at start (compared
with :func:`hmac.compare_digest`); without a token configured the server is read-only.
Request bodies are limited (``max_body`` bytes, 413 beyond, whether or not the client sends
a Content-Length). Errors are JSON ``{"error": "..."}`` with a 4xx status: 400 bad input,
401 wrong or missing token, 403 writes disabled, 404 unknown robot, 409 a contradicting row,
413 too large, 422 a body that is not a JSON object. Pages escape every stored string and are
sent with a Content-Security-Policy that allows nothing but inline styles and data: images.
"""
from __future__ import annotations

import hmac
import json
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException

from kinrel._core.jsonio import dumps
from kinrel._core.validation import KinrelError
from kinrel.fleet.compute import fleet_status, robot_forecast
from kinrel.fleet.pages import fleet_page, robot_page
from kinrel.fleet.records import load_fleet
from kinrel.fleet.store import Conflict, UnknownRobot, open_db, post_check, post_failure

__all__ = ["create_app"]

_CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; base-uri 'none'; form-action 'none'"


_HEADERS = [(b"content-security-policy", _CSP.encode()), (b"x-content-type-options", b"nosniff"),
            (b"referrer-policy", b"no-referrer")]


class _Guard:
    """ASGI middleware: security headers on every response; request bodies over ``limit`` bytes
    refused (413, JSON) before the app reads them."""

    def __init__(self, app, limit: int):
        self.app = app
        self.limit = int(limit)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def send_with_headers(msg):
            if msg["type"] == "http.response.start":
                msg = {**msg, "headers": list(msg.get("headers") or []) + _HEADERS}
            await send(msg)

        return await self._limited(scope, receive, send_with_headers)

    async def _reject(self, send, status=413, message=None):
        body = json.dumps({"error": message or f"request body too large: at most {self.limit} bytes"}).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})

    async def _limited(self, scope, receive, send):
        if scope["method"] in ("GET", "HEAD", "OPTIONS"):
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None:
            if not length.isdigit():
                return await self._reject(send, 400, "Content-Length: expected a number of bytes")
            if int(length) > self.limit:
                return await self._reject(send)
        chunks, total, more = [], 0, True
        while more:
            msg = await receive()
            if msg["type"] == "http.disconnect":
                return
            part = msg.get("body", b"")
            total += len(part)
            if total > self.limit:
                return await self._reject(send)
            chunks.append(part)
            more = msg.get("more_body", False)
        replayed = False

        async def replay():
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": b"".join(chunks), "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)


def create_app(db: str, *, token: str | None = None, max_body: int = 65536, growth_limit: float = 0.2,
               within_h: float = 1000.0, title: str = "kinrel fleet"):
    """The FastAPI application on the fleet database ``db``.

    Parameters
    ----------
    db : str
        SQLite file or database URL (an existing fleet database, :func:`kinrel.fleet.init_db`).
    token : str, optional
        The write token; None: read-only.
    max_body : int
        Largest request body accepted (bytes).
    growth_limit, within_h : float
        The alert triggers (:func:`kinrel.fleet.fleet_status`).
    title : str

    Returns
    -------
    fastapi.FastAPI
    """
    if token is not None and (not isinstance(token, str) or len(token) < 8):
        raise KinrelError("token: expected at least 8 characters (or none for a read-only server)")
    engine = open_db(db)
    app = FastAPI(title=title, docs_url=None, redoc_url=None, openapi_url=None)
    app.add_middleware(_Guard, limit=max_body)
    app.state.engine = engine

    def jresp(obj: Any, status: int = 200) -> Response:
        return Response(dumps(obj), status_code=status, media_type="application/json")

    def err(status: int, message: str) -> Response:
        return JSONResponse({"error": message}, status_code=status)

    @app.exception_handler(HTTPException)
    async def _http(request, exc):
        return err(exc.status_code, str(exc.detail))

    @app.exception_handler(RequestValidationError)
    async def _invalid(request, exc):
        first = exc.errors()[0] if exc.errors() else {}
        return err(422, f"request body: expected a JSON object; {first.get('msg', 'invalid')}")

    @app.exception_handler(UnknownRobot)
    async def _unknown(request, exc):
        return err(404, str(exc))

    @app.exception_handler(Conflict)
    async def _conflict(request, exc):
        return err(409, str(exc))

    @app.exception_handler(KinrelError)
    async def _bad(request, exc):
        return err(400, str(exc))

    def authorised(request: Request) -> None:
        if token is None:
            raise HTTPException(403, "writes are disabled: the server was started without a token "
                                     "(kinrel serve --token-file FILE or KINREL_FLEET_TOKEN)")
        got = request.headers.get("authorization", "")
        scheme, _, value = got.partition(" ")
        if scheme.lower() != "bearer" or not hmac.compare_digest(value.strip().encode(), token.encode()):
            raise HTTPException(401, "authorization: expected 'Bearer <token>' with the server's write token")

    def status():
        return fleet_status(engine, growth_limit=growth_limit, within_h=within_h)

    def robot_bundle(serial: str):
        data = load_fleet(engine)
        robot = data.robot(serial)
        st = fleet_status(data, growth_limit=growth_limit, within_h=within_h)
        return robot, st.robot(serial), robot_forecast(robot, within_h=within_h), st

    @app.get("/healthz")
    def healthz():
        return jresp({"ok": True})

    @app.get("/", response_class=HTMLResponse)
    def index():
        return HTMLResponse(fleet_page(status(), title=title))

    @app.get("/robots/{serial}", response_class=HTMLResponse)
    def robot_html(serial: str):
        robot, st, fc, fleet = robot_bundle(serial)
        return HTMLResponse(robot_page(robot, st, fc, fleet.mcf))

    @app.get("/api/fleet")
    def api_fleet():
        d = status().to_dict()
        d.pop("mcf", None)
        return jresp(d)

    @app.get("/api/mcf")
    def api_mcf():
        st = status()
        return jresp({"mcf": None if st.mcf is None else st.mcf.to_dict(),
                      "shared_intensity": None if st.shared_intensity is None else st.shared_intensity.to_dict()})

    @app.get("/api/robots/{serial}")
    def api_robot(serial: str):
        robot, st, fc, _ = robot_bundle(serial)
        return jresp({"status": st.to_dict(), "forecast": None if fc is None else fc.to_dict(),
                      "checks": list(robot.checks), "failures": list(robot.failures),
                      "calibrations": list(robot.calibrations)})

    async def write(request: Request, serial: str, store) -> Response:
        authorised(request)  # the token first: nothing of an unauthorised body is read as JSON
        try:
            payload = json.loads(await request.body())
        except (ValueError, UnicodeDecodeError):
            return err(422, "request body: expected a JSON object, got text that is not JSON")
        if not isinstance(payload, dict):
            return err(422, f"request body: expected a JSON object, got {type(payload).__name__}")
        r = await run_in_threadpool(store, engine, serial, payload)
        return jresp(r, 201 if r["stored"] else 200)

    @app.post("/api/robots/{serial}/checks")
    async def api_post_check(request: Request, serial: str):
        return await write(request, serial, post_check)

    @app.post("/api/robots/{serial}/failures")
    async def api_post_failure(request: Request, serial: str):
        return await write(request, serial, post_failure)

    return app
