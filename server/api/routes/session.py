"""The console's login: a key checked once, then kept in an HttpOnly cookie.

The cookie lets plain links, images and the embedded 3D view (/viewer/) through without the
key in their URL. It is HttpOnly (page scripts cannot read it) and SameSite=Strict (other
sites' pages cannot make the browser send it), and lives as long as the browser session
unless the operator asks to be remembered.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from server.api.deps import KEY_COOKIE, SettingsDep, key_matches
from server.api.errors import error_responses

router = APIRouter(prefix="/api", tags=["session"])
REMEMBER_S = 30 * 24 * 3600


class SessionState(BaseModel):
    cookie: bool
    """Whether the response sets the key cookie (False: it clears it)."""
    remember: bool
    """Whether the cookie outlives the browser session (30 days)."""


class SessionLogin(BaseModel):
    model_config = ConfigDict(extra="forbid")
    key: str = Field(min_length=1, max_length=4096)
    """The server's API key (VANTAGE_API_KEY)."""
    remember: bool = False
    """Keep the cookie for 30 days instead of the browser session."""


@router.post("/session", response_model=SessionState, responses=error_responses(401, 422))
def login(body: SessionLogin, request: Request, settings: SettingsDep) -> JSONResponse:
    """Check the key and set it as the console's cookie; 401 for a wrong key."""
    if settings.api_key and not key_matches(settings, None, body.key):
        raise HTTPException(401, "wrong API key", headers={"WWW-Authenticate": "Bearer"})
    response = JSONResponse({"cookie": True, "remember": body.remember})
    response.set_cookie(
        KEY_COOKIE,
        body.key,
        max_age=REMEMBER_S if body.remember else None,
        path="/",
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
    )
    return response


@router.delete("/session", response_model=SessionState, responses=error_responses(401))
def logout() -> JSONResponse:
    """Forget the cookie (the console's "Forget key"); like every /api route, with the key."""
    response = JSONResponse({"cookie": False, "remember": False})
    response.delete_cookie(KEY_COOKIE, path="/", httponly=True, samesite="strict")
    return response
