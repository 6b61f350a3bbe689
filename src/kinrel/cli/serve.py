"""``kinrel serve --db URL``: the fleet dashboard and JSON API (FastAPI + uvicorn), on loopback by default."""
from __future__ import annotations

import os
import sys

TOKEN_ENV = "KINREL_FLEET_TOKEN"
# How long an idle keep-alive connection stays open (s). It must exceed the idle time after which
# clients drop a pooled connection themselves (httpx: 5 s): a server that closes first
# races the client's next request on that connection, which then sees a reset (httpx.ReadError).
KEEP_ALIVE_S = 120.0
_LOG_LEVELS = ("critical", "error", "warning", "info", "debug", "trace")


def register(sub) -> None:
    p = sub.add_parser(
        "serve",
        help="serve the fleet dashboard and its JSON API (docs/fleet.md)",
        description="Serve the fleet table, a page per robot and a JSON API on a fleet database. Writes (POST "
        f"checks and failures) need the token from --token-file or the environment variable {TOKEN_ENV}; without "
        "one the server is read-only. Binds to 127.0.0.1 unless --host says otherwise.",
    )
    p.add_argument("--db", required=True, metavar="URL", help="SQLite file or database URL")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1, loopback only)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000; 0 picks a free one)")
    p.add_argument("--token-file", metavar="FILE", help=f"file holding the write token (else ${TOKEN_ENV})")
    p.add_argument("--max-body", type=int, default=65536, metavar="BYTES", help="largest request body (default 65536)")
    p.add_argument("--keep-alive", type=float, default=KEEP_ALIVE_S, metavar="SECONDS",
                   help=f"close a keep-alive connection idle this long (default {KEEP_ALIVE_S:g}; keep it above the "
                   "clients' own idle timeout, see docs/fleet.md)")
    p.add_argument("--log-level", default="warning", choices=_LOG_LEVELS,
                   help="uvicorn's log level on stderr (default warning; info adds one access line a request, "
                   "trace also the connections opened and closed)")
    p.add_argument("--growth-limit", type=float, default=0.2, help="the paper's trigger (default 0.2 = 20 %%)")
    p.add_argument("--within-h", type=float, default=1000.0, help="the forecast trigger's horizon in hours (default 1000)")
    p.set_defaults(func=run)


def _token(args):
    from kinrel._core.validation import KinrelError

    if args.token_file:
        try:
            with open(args.token_file, encoding="utf-8") as fh:
                tok = fh.read().strip()
        except OSError as exc:
            raise KinrelError(f"--token-file: cannot read {args.token_file!r} ({exc.strerror})") from None
        if not tok:
            raise KinrelError(f"--token-file: {args.token_file!r} is empty")
        return tok
    tok = os.environ.get(TOKEN_ENV, "").strip()
    return tok or None


def run(args) -> int:
    import uvicorn

    from kinrel._core.validation import KinrelError
    from kinrel.fleet.server import create_app

    if not 0 <= args.port <= 65535:
        raise KinrelError(f"--port: expected 0..65535, got {args.port}")
    if args.max_body < 256:
        raise KinrelError(f"--max-body: expected at least 256 bytes, got {args.max_body}")
    if not 0 < args.keep_alive < 86400:
        raise KinrelError(f"--keep-alive: expected seconds in (0, 86400), got {args.keep_alive:g}")
    token = _token(args)
    app = create_app(args.db, token=token, max_body=args.max_body, growth_limit=args.growth_limit, within_h=args.within_h)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"kinrel serve: warning: listening on {args.host}, not only loopback", file=sys.stderr)
    print(f"kinrel serve: http://{args.host}:{args.port}/ ({'writes need the token' if token else 'read-only: no token'})",
          file=sys.stderr, flush=True)
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level,
                access_log=args.log_level in ("info", "debug", "trace"), timeout_keep_alive=args.keep_alive)
    return 0
