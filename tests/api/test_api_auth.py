"""API key (SPEC 2.5) and the loopback rule: no key, no outside binding."""

from __future__ import annotations

import asyncio
import subprocess
import sys

import httpx
import pytest
import websockets
from live_server import REPO, wait_status
from websockets.exceptions import ConnectionClosed

from server.settings import Settings

KEY = "s3cret-key-for-tests"
BODY = {
    "name": "k",
    "world": "lab",
    "planner": "frontier",
    "robots": [{"name": "a"}],
    "panorama_width": 128,
    "max_panoramas": 2,
}


def test_non_loopback_needs_a_key(tmp_path):
    with pytest.raises(ValueError, match="VANTAGE_API_KEY"):
        Settings(host="0.0.0.0", data_dir=tmp_path)
    assert Settings(host="0.0.0.0", api_key="k", data_dir=tmp_path).api_key == "k"
    assert Settings(host="::1", data_dir=tmp_path).host == "::1"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "server.cli",
            "serve",
            "--host",
            "0.0.0.0",
            "--data-dir",
            str(tmp_path),
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
        env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)},
    )
    assert run.returncode == 2 and "VANTAGE_API_KEY" in run.stderr


def test_api_key_guards_every_route_but_health(start_server):
    server = start_server({"VANTAGE_API_KEY": KEY})
    base = server.url
    assert httpx.get(f"{base}/api/health").status_code == 200
    for path in ("/api/missions", "/api/worlds", "/api/missions/1/panoramas"):
        r = httpx.get(f"{base}{path}")
        assert r.status_code == 401 and "API key" in r.json()["detail"]
        wrong = httpx.get(f"{base}{path}", headers={"Authorization": "Bearer nope"})
        assert wrong.status_code == 401
    assert httpx.post(f"{base}/api/missions", json=BODY).status_code == 401

    auth = {"Authorization": f"Bearer {KEY}"}
    with httpx.Client(base_url=base, headers=auth, timeout=30) as client:
        mid = client.post("/api/missions", json=BODY).json()["id"]
        assert client.post(f"/api/missions/{mid}/start").status_code == 200
        # The server's own sim robots present the key too.
        assert wait_status(client, mid, {"completed"})["panorama_count"] == 2

    # Reads also take the key as ?access_token= (plain links and <img> in the console);
    # actions do not.
    archive = httpx.get(f"{base}/api/missions/{mid}/archive", params={"access_token": KEY})
    assert archive.status_code == 200 and archive.content[:2] == b"PK"
    wrong = httpx.get(f"{base}/api/missions/{mid}/archive", params={"access_token": "nope"})
    assert wrong.status_code == 401
    stop = httpx.post(f"{base}/api/missions/{mid}/stop", params={"access_token": KEY})
    assert stop.status_code == 401

    async def sockets():
        async with websockets.connect(f"{server.ws_url}/api/missions/{mid}/events") as ws:
            with pytest.raises(ConnectionClosed) as closed:
                await ws.recv()
            assert closed.value.rcvd.code == 4401
        url = f"{server.ws_url}/api/missions/{mid}/events?access_token={KEY}"
        async with websockets.connect(url) as ws:
            assert "status" in await asyncio.wait_for(ws.recv(), 10)

    asyncio.run(sockets())


def test_the_key_is_checked_before_the_body_is_read(start_server):
    server = start_server({"VANTAGE_API_KEY": KEY})
    bad_json = {"Content-Type": "application/json"}
    for path in ("/api/missions", "/api/missions/1/start"):
        r = httpx.post(f"{server.url}{path}", content=b"{not json", headers=bad_json)
        assert r.status_code == 401, (path, r.text)
        assert "API key" in r.json()["detail"]
    # With the key the same body is the 422 it deserves.
    auth = {**bad_json, "Authorization": f"Bearer {KEY}"}
    r = httpx.post(f"{server.url}/api/missions", content=b"{not json", headers=auth)
    assert r.status_code == 422 and "malformed JSON" in r.json()["detail"]


def test_the_console_cookie_stands_for_the_key(start_server):
    server = start_server({"VANTAGE_API_KEY": KEY})
    base = server.url
    assert httpx.post(f"{base}/api/session", json={"key": "nope"}).status_code == 401
    assert httpx.post(f"{base}/api/session", json={}).status_code == 422
    login = httpx.post(f"{base}/api/session", json={"key": KEY})
    assert login.status_code == 200 and login.json() == {"cookie": True, "remember": False}
    cookie = login.headers["set-cookie"]
    assert "vantage_key=" in cookie and "HttpOnly" in cookie
    assert "samesite=strict" in cookie.lower() and "Max-Age" not in cookie  # a session cookie
    remembered = httpx.post(f"{base}/api/session", json={"key": KEY, "remember": True})
    assert "Max-Age=2592000" in remembered.headers["set-cookie"]
    with httpx.Client(base_url=base, cookies=login.cookies, timeout=30) as browser:
        assert browser.get("/api/missions").status_code == 200
        created = browser.post("/api/missions", json=BODY)
        assert created.status_code == 201
        assert browser.get(f"/viewer/missions/{created.json()['id']}/").status_code == 200
        logout = browser.delete("/api/session")
        assert logout.status_code == 200 and 'vantage_key=""' in logout.headers["set-cookie"]
    wrong = httpx.get(f"{base}/api/missions", cookies={"vantage_key": "nope"})
    assert wrong.status_code == 401
    assert httpx.get(f"{base}/viewer/missions/1/").status_code == 401
    assert httpx.delete(f"{base}/api/session").status_code == 401
