"""Request models and HTTP guards of the arm server (:mod:`teachbot.robots.arm.server.state`).

Every request is validated *before* it takes effect: strict pydantic models (no string-to-number
coercion, no booleans as numbers, finite floats only, signed and ranged fields, no unknown keys), a
size limit on bodies and ids, and ASGI guards a browser cannot get past:

* bodies over ``max_body`` bytes are refused with 413 (read at most ``max_body + 1`` bytes);
* a request carrying an ``Origin`` header not in ``allowed_origins`` is refused with 403 — a web
  page in a browser on the same machine always sends one on a cross-site POST;
* a POST with a body that is not ``application/json`` is refused with 415, so a CORS-less "simple"
  request (``text/plain``, form data) cannot reach a handler;
* without a token the ``Host`` header must name a loopback host (a DNS-rebinding page cannot talk
  to the server under its own name).
"""

from typing import Annotated, Any, Literal, TypedDict

from pydantic import BaseModel, ConfigDict, Field, StringConstraints, ValidationError

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
CommandId = Annotated[str, StringConstraints(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.:\-]+$")]
PathName = Annotated[str, StringConstraints(min_length=1, max_length=64, pattern=r"^/[A-Za-z0-9_./\-]*$")]
MAX_BODY = 16 * 1024  # bytes: a move is < 200
STRICT = ConfigDict(strict=True, extra="forbid")


class Limits(BaseModel):
    """Server-side bounds that shape the request models (and so the OpenAPI schema)."""

    n: int
    min_speed: float = 1e-3  # rad/s
    max_speed: float = 10.0  # rad/s
    max_move_ticks: int = 1000  # control periods one move may ask for
    max_latency_s: float = 10.0  # an injected latency above this would look like a dead server
    max_overcurrent: float = 1000.0  # A


class MoveRequest(BaseModel):
    """The fields of a move body (the static type of every arm's ``MoveBody``, which narrows them)."""

    model_config = STRICT
    id: CommandId
    joints: list[FiniteFloat]
    mode: Literal["absolute", "relative"] = "absolute"
    speed: float | None = None
    ticks: int | None = None


ClientName = Annotated[str, StringConstraints(min_length=1, max_length=64, pattern=r"^[ -~]+$")]


class LeaseRequest(BaseModel):
    """``POST /lease``: who asks (shown to other clients) and how long silence may last."""

    model_config = STRICT
    client: ClientName = "anonymous"
    ttl_s: Annotated[float, Field(ge=0.5, le=300.0, allow_inf_nan=False)] = 10.0


class GripperRequest(BaseModel):
    model_config = STRICT
    id: CommandId | None = None
    action: Literal["open", "close"]


class ResetRequest(BaseModel):
    model_config = STRICT
    positions: list[FiniteFloat] | None = None
    seed: int | None = None


class RequestModels(TypedDict):
    """The request-body models of one arm: subclasses of the ``*Request`` classes, bounded by its
    :class:`Limits` (joint count, speed, ticks, fault sizes)."""

    move: type[MoveRequest]
    gripper: type[GripperRequest]
    faults: type[BaseModel]  # the fields of server.state.Faults, bounded; read through model_dump()
    reset: type[ResetRequest]


def request_models(lim: Limits) -> RequestModels:
    """The request-body models for an arm with ``lim.n`` joints (every bounded field re-declared)."""
    n = lim.n
    Joints = Annotated[list[FiniteFloat], Field(min_length=n, max_length=n)]

    class MoveBody(MoveRequest):
        model_config = STRICT
        id: CommandId
        joints: Joints  # list[FiniteFloat] narrowed to n joints
        mode: Literal["absolute", "relative"] = "absolute"
        # >= min_speed, not just > 0: a denormal speed times dt underflows to 0 (found by the fuzz)
        speed: Annotated[float, Field(ge=lim.min_speed, le=lim.max_speed, allow_inf_nan=False)] | None = None
        ticks: Annotated[int, Field(ge=1, le=lim.max_move_ticks)] | None = None

    class GripperBody(GripperRequest):
        model_config = STRICT
        id: CommandId | None = None
        action: Literal["open", "close"]

    Rate = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]

    class FaultsBody(BaseModel):
        model_config = STRICT
        latency_s: Annotated[float, Field(ge=0.0, le=lim.max_latency_s, allow_inf_nan=False)] = 0.0
        drop_rate: Rate = 0.0
        lose_rate: Rate = 0.0
        error_rate: Rate = 0.0
        malformed_rate: Rate = 0.0
        stuck: bool = False
        overcurrent: Annotated[float, Field(ge=0.0, le=lim.max_overcurrent, allow_inf_nan=False)] = 0.0
        paths: Annotated[list[PathName], Field(max_length=16)] = []
        seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0

    class ResetBody(ResetRequest):
        model_config = STRICT
        positions: Joints | None = None
        seed: Annotated[int, Field(ge=0, le=2**63 - 1)] | None = None

    return {"move": MoveBody, "gripper": GripperBody, "faults": FaultsBody, "reset": ResetBody}


def short_errors(e: ValidationError | Any) -> str:
    """One line per bad field, without echoing the (possibly huge) input back."""
    errs = e.errors() if hasattr(e, "errors") else []
    parts = []
    for err in errs[:4]:
        loc = ".".join(str(x) for x in err.get("loc", ()) if x != "body") or "body"
        parts.append(f"{loc[:40]}: {str(err.get('msg', ''))[:80]}")
    return "; ".join(parts) or str(e)[:200]


LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")


class Guards:
    """Pure ASGI middleware: body size, Origin, content type and (tokenless) Host checks."""

    def __init__(
        self,
        app: Any,
        max_body: int = MAX_BODY,
        allowed_origins: tuple[str, ...] = (),
        check_host: bool = True,
    ):
        self.app, self.max_body = app, max_body
        self.allowed_origins, self.check_host = allowed_origins, check_host

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        origin = headers.get("origin")
        if origin is not None and origin not in self.allowed_origins:
            return await _reply(send, 403, f"origin {origin[:80]!r} not allowed")
        if headers.get("sec-fetch-site") == "cross-site":
            return await _reply(send, 403, "cross-site request refused")
        if self.check_host:
            host = headers.get("host", "")
            name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
            if name not in LOOPBACK_HOSTS:
                return await _reply(send, 421, f"host {host[:80]!r} is not loopback (serve with a token)")
        declared = headers.get("content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.max_body):
            return await _reply(send, 413, f"body over {self.max_body} bytes")
        body, more = b"", True
        while more:  # read (at most max_body + 1 bytes) before the app sees anything
            msg = await receive()
            if msg["type"] == "http.disconnect":
                return
            body += msg.get("body", b"")
            more = msg.get("more_body", False)
            if len(body) > self.max_body:
                return await _reply(send, 413, f"body over {self.max_body} bytes")
        ctype = headers.get("content-type", "").split(";")[0].strip().lower()
        if body and scope["method"] in ("POST", "PUT", "PATCH") and ctype != "application/json":
            return await _reply(send, 415, "request bodies must be application/json")
        sent = False

        async def replay() -> Any:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


async def _reply(send: Any, status: int, detail: str) -> None:
    import json

    data = json.dumps({"detail": detail}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(data)).encode())]
    if status == 413:  # the body was not read: the connection cannot carry another request
        headers.append((b"connection", b"close"))  # (a reused one was reset: found by the fuzz)
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": data})
