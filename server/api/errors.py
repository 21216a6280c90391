"""Every error is JSON {"detail": message}; bad input is a 4xx, never a 500."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import compile_path

from server.api.schemas import ErrorMessage, ValidationErrorMessage
from server.missions.states import IllegalTransitionError
from server.worlds.errors import WorldError

log = logging.getLogger("vantage.api")
HTTP_METHODS = {"get", "put", "post", "delete", "options", "head", "patch", "trace"}

ERROR_DESCRIPTIONS = {
    401: "Missing or wrong API key (send 'Authorization: Bearer <key>')",
    404: "No such mission, panorama, world or map",
    409: "The mission's state does not allow it, or the name is taken",
    413: "The upload is larger than the server's limit",
    422: "Invalid request: a malformed body or parameter, an unreadable map, a bad start",
}


def error_responses(*statuses: int) -> dict[int | str, dict]:
    """OpenAPI `responses=` for the errors a route answers with, in the handlers' shape."""
    return {
        status: {
            "model": ValidationErrorMessage if status == 422 else ErrorMessage,
            "description": ERROR_DESCRIPTIONS[status],
        }
        for status in statuses
    }


def _validation_message(exc: RequestValidationError) -> str:
    parts = []
    for error in exc.errors()[:5]:
        loc = ".".join(str(p) for p in error.get("loc", ()) if p != "body")
        if error.get("type") == "json_invalid":
            parts.append(f"malformed JSON: {error.get('ctx', {}).get('error', error['msg'])}")
        else:
            parts.append(f"{loc or 'body'}: {error['msg']}")
    return "; ".join(parts) or "invalid request"


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        errors = [
            {"loc": list(e.get("loc", ())), "msg": e.get("msg"), "type": e.get("type")}
            for e in exc.errors()[:20]
        ]
        return JSONResponse({"detail": _validation_message(exc), "errors": errors}, 422)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        if exc.status_code == 400:  # FastAPI could not read the body (not UTF-8, say)
            return JSONResponse({"detail": f"malformed body: {exc.detail}", "errors": []}, 422)
        if exc.status_code == 405:
            allow = _allowed_methods(app, request)
            headers = {"Allow": ", ".join(allow)} if allow else exc.headers
            return JSONResponse({"detail": exc.detail}, 405, headers=headers)
        return await http_exception_handler(request, exc)

    @app.exception_handler(IllegalTransitionError)
    async def _conflict(request: Request, exc: IllegalTransitionError):
        return JSONResponse({"detail": str(exc)}, 409)

    @app.exception_handler(WorldError)
    async def _world(request: Request, exc: WorldError):
        return JSONResponse({"detail": str(exc)}, 422)

    @app.exception_handler(LookupError)
    async def _missing(request: Request, exc: LookupError):
        return JSONResponse({"detail": str(exc).strip("'\"")}, 404)

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return JSONResponse({"detail": f"internal error: {type(exc).__name__}"}, 500)


def _allowed_methods(app: FastAPI, request: Request) -> list[str]:
    """The methods the schema documents for this path. Starlette's 405 names only its first
    route's methods, and GET and POST /api/missions are two routes."""
    path = request.scope.get("path", "")
    for template, item in app.openapi()["paths"].items():
        if compile_path(template)[0].match(path):
            return sorted(m.upper() for m in item if m in HTTP_METHODS)
    return []
