"""Schemathesis over the served /openapi.json against a real keyed server: no 5xx, and every
status, content type, header and body as the schema declares (110 s on SQLite, the default,
and 40 s on PostgreSQL, where only the storage differs).

A completed mission is stored first, and path ids are drawn half the time from its real
ids, so the fuzzer reaches the routes' code and not only their 404s.

Schemathesis runs one worker: with two threads, Python 3.11's ast.parse (which hypothesis
calls to describe a filter) can fail with "AST constructor recursion depth mismatch"
(CPython gh-106905), a crash of the fuzzer itself that CI once reported as our failure.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import httpx
from live_server import lab_mission, wait_status

KEY = "fuzz-key"
CHECKS = (
    "not_a_server_error",
    "status_code_conformance",
    "content_type_conformance",
    "response_headers_conformance",
    "response_schema_conformance",
    "allow_header_conformance",
)
FUZZ_SECONDS = {"sqlite": 110, "postgresql": 40}
"""How long schemathesis runs per backend; VANTAGE_FUZZ_SECONDS sets both."""
CONFIG = """
[dictionaries.stored_ids]
values = [{ids}]

[parameters]
"path.mission_id" = {{ dictionary = "stored_ids", probability = 0.5 }}
"path.panorama_id" = {{ dictionary = "stored_ids", probability = 0.5 }}
"""


def schemathesis() -> str:
    """The schemathesis command beside this interpreter (the test extra installs it)."""
    path = Path(sys.executable).with_name("schemathesis")
    assert path.exists(), "schemathesis is not installed: pip install -e '.[test]'"
    return str(path)


def test_schemathesis_finds_no_server_error_and_no_schema_mismatch(start_server, tmp_path, backend):
    max_time_s = int(os.environ.get("VANTAGE_FUZZ_SECONDS", FUZZ_SECONDS[backend]))
    server = start_server({"VANTAGE_API_KEY": KEY, "VANTAGE_ENABLE_VISER": "0"})
    auth = {"Authorization": f"Bearer {KEY}"}
    with httpx.Client(base_url=server.url, headers=auth, timeout=30) as client:
        mid = client.post("/api/missions", json=lab_mission("stored", "a")).json()["id"]
        client.post(f"/api/missions/{mid}/start").raise_for_status()
        wait_status(client, mid, {"completed"})
        ids = [p["id"] for p in client.get(f"/api/missions/{mid}/panoramas").json()]
    config = tmp_path / "schemathesis.toml"
    config.write_text(CONFIG.format(ids=", ".join(map(str, sorted({mid, *ids})))))
    cmd = [schemathesis(), "--no-color", "--config-file", str(config)]
    cmd += ["run", f"{server.url}/openapi.json"]
    cmd += ["-H", f"Authorization: Bearer {KEY}", "--max-time", str(max_time_s)]
    cmd += ["--checks", ",".join(CHECKS), "--workers", "1", "--request-timeout", "30"]
    done = subprocess.run(
        cmd, cwd=tmp_path, capture_output=True, text=True, timeout=max_time_s + 120
    )
    report = done.stdout + done.stderr
    assert done.returncode == 0, report[-6000:]
    assert "Test cases:" in report and "API Operations:" in report, report[-2000:]
