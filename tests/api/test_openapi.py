"""The OpenAPI schema is the truth: every route declares its body, and real bodies match it.

Real responses are checked twice: against the pydantic models (which forbid undeclared
fields) and against the served /openapi.json itself, with a small JSON Schema checker for
the keywords FastAPI emits, since that document is what clients and fuzzers read.
"""

from __future__ import annotations

import dataclasses

import httpx
import pytest
from live_server import lab_mission, wait_status
from pydantic import TypeAdapter

from server.api.schemas import (
    ActionResult,
    ArchiveSize,
    DecisionPublic,
    ErrorMessage,
    Health,
    MissionCreated,
    MissionPublic,
    PanoramaPublic,
    PlannerPublic,
    ValidationErrorMessage,
    ViewerInfo,
    WorldPublic,
)
from server.explore.planners import PlannerOptions
from server.explore.registry import PLANNERS

OPTION_FIELDS = {f.name for f in dataclasses.fields(PlannerOptions)}
METHODS = {"get", "post", "put", "patch", "delete"}
JSON = "application/json"
TYPES = {
    "object": dict,
    "array": list,
    "string": str,
    "boolean": bool,
    "null": type(None),
}


@pytest.fixture(scope="module")
def openapi(client) -> dict:
    response = client.get("/openapi.json")
    assert response.status_code == 200
    return response.json()


def operations(openapi: dict):
    for path, item in openapi["paths"].items():
        for method, operation in item.items():
            if method in METHODS:
                yield path, method, operation


def resolve(openapi: dict, schema: dict) -> dict:
    while "$ref" in schema:
        name = schema["$ref"].removeprefix("#/components/schemas/")
        schema = openapi["components"]["schemas"][name]
    return schema


def problems(openapi: dict, schema: dict, value, where: str = "$") -> list[str]:
    """Where `value` breaks `schema` (the JSON Schema keywords FastAPI and pydantic emit)."""
    schema = resolve(openapi, schema)
    for key in ("anyOf", "oneOf"):
        if key in schema:
            fits = [not problems(openapi, s, value, where) for s in schema[key]]
            wanted = 1 if key == "oneOf" else None
            ok = fits.count(True) == wanted if wanted else any(fits)
            return [] if ok else [f"{where}: fits {fits.count(True)} of {key}"]
    if "const" in schema and value != schema["const"]:
        return [f"{where}: {value!r} is not {schema['const']!r}"]
    if "enum" in schema and value not in schema["enum"]:
        return [f"{where}: {value!r} not in {schema['enum']}"]
    kind = schema.get("type")
    if kind == "integer":
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif kind == "number":
        ok = isinstance(value, int | float) and not isinstance(value, bool)
    elif kind:
        ok = isinstance(value, TYPES[kind])
    else:
        ok = True
    if not ok:
        return [f"{where}: {value!r} is not {kind}"]
    found = []
    if isinstance(value, dict):
        properties = schema.get("properties", {})
        found += [f"{where}: no {k!r}" for k in schema.get("required", []) if k not in value]
        if schema.get("additionalProperties") is False:
            found += [f"{where}: undeclared {k!r}" for k in value if k not in properties]
        extra = schema.get("additionalProperties")
        for k, v in value.items():
            sub = properties.get(k, extra if isinstance(extra, dict) else None)
            if sub is not None:
                found += problems(openapi, sub, v, f"{where}.{k}")
    if isinstance(value, list):
        prefix = schema.get("prefixItems", [])
        if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", len(value)):
            found.append(f"{where}: {len(value)} items")
        for i, v in enumerate(value):
            sub = prefix[i] if i < len(prefix) else schema.get("items")
            if sub is not None:
                found += problems(openapi, sub, v, f"{where}[{i}]")
    return found


def check(openapi: dict, response: httpx.Response, path: str, method: str = "get"):
    """The response's body against its route's declared schema for its status; the body."""
    declared = openapi["paths"][path][method]["responses"]
    status = str(response.status_code)
    assert status in declared, f"{method} {path} answered {status}, declares {list(declared)}"
    body = response.json()
    schema = declared[status]["content"][JSON]["schema"]
    assert problems(openapi, schema, body) == [], (path, status)
    return body


def test_every_route_declares_its_success_body(openapi):
    routes = list(operations(openapi))
    assert len(routes) >= 20
    for path, method, operation in routes:
        success = {s: r for s, r in operation["responses"].items() if s.startswith("2")}
        assert success, f"{method} {path} declares no 2xx response"
        for status, response in success.items():
            content = response.get("content")
            assert content, f"{method} {path} {status} declares no body"
            for media_type, body in content.items():
                if media_type == JSON:
                    schema = resolve(openapi, body["schema"])
                    assert schema.get("type") or schema.get("anyOf"), (path, status)
                else:
                    assert body["schema"]["format"] == "binary", (path, media_type)


def test_errors_are_declared_in_the_handlers_shape(openapi):
    assert "HTTPValidationError" not in openapi["components"]["schemas"]
    for path, method, operation in operations(openapi):
        responses = operation["responses"]
        if path != "/api/health":
            assert "401" in responses, f"{method} {path} does not declare the API key's 401"
        if operation.get("parameters") or operation.get("requestBody"):
            assert "422" in responses, f"{method} {path}"
        for status, response in responses.items():
            if status.startswith("4"):
                ref = response["content"][JSON]["schema"]["$ref"]
                assert ref.endswith(("/ErrorMessage", "/ValidationErrorMessage")), (path, status)
    for action in ("start", "pause", "resume", "stop"):
        operation = openapi["paths"][f"/api/missions/{{mission_id}}/{action}"]["post"]
        assert {"200", "404", "409"} <= set(operation["responses"])


def test_real_responses_match_their_models(client, openapi):
    Health.model_validate(check(openapi, client.get("/api/health"), "/api/health"))
    ViewerInfo.model_validate(check(openapi, client.get("/api/viewer"), "/api/viewer"))
    worlds = check(openapi, client.get("/api/worlds"), "/api/worlds")
    TypeAdapter(list[WorldPublic]).validate_python(worlds)
    planners = check(openapi, client.get("/api/planners"), "/api/planners")
    TypeAdapter(list[PlannerPublic]).validate_python(planners)

    created = client.post("/api/missions", json=lab_mission("schema", "a", "b"))
    assert created.status_code == 201
    mission = MissionCreated.model_validate(check(openapi, created, "/api/missions", "post"))
    item = "/api/missions/{mission_id}"
    got = check(openapi, client.get(f"/api/missions/{mission.id}"), item)
    assert MissionPublic.model_validate(got).robots[0].id == mission.robots[0].id
    started = client.post(f"/api/missions/{mission.id}/start")
    ActionResult.model_validate(check(openapi, started, f"{item}/start", "post"))
    wait_status(client, mission.id, {"completed"})
    missions = check(openapi, client.get("/api/missions"), "/api/missions")
    TypeAdapter(list[MissionPublic]).validate_python(missions)

    panoramas = client.get(f"/api/missions/{mission.id}/panoramas")
    listed = check(openapi, panoramas, f"{item}/panoramas")
    assert len(TypeAdapter(list[PanoramaPublic]).validate_python(listed)) == 3
    decisions = check(
        openapi, client.get(f"/api/missions/{mission.id}/decisions"), f"{item}/decisions"
    )
    assert TypeAdapter(list[DecisionPublic]).validate_python(decisions)
    size = client.get(f"/api/missions/{mission.id}/archive/size")
    assert ArchiveSize.model_validate(check(openapi, size, f"{item}/archive/size")).exact

    ErrorMessage.model_validate(check(openapi, client.get("/api/missions/999999"), item))
    conflict = client.post(f"/api/missions/{mission.id}/pause")
    ErrorMessage.model_validate(check(openapi, conflict, f"{item}/pause", "post"))
    invalid = client.get("/api/missions/nope")
    assert ValidationErrorMessage.model_validate(check(openapi, invalid, item)).errors
    bad_start = client.post(
        "/api/missions",
        json={**lab_mission("wall"), "robots": [{"name": "a", "start": [-100.0, -100.0]}]},
    )
    ValidationErrorMessage.model_validate(check(openapi, bad_start, "/api/missions", "post"))


def test_live_robots_match_the_robot_model(client, openapi):
    """A running mission's robots come from its live runner (with their ids)."""
    body = {**lab_mission("live", "a"), "robots": [{"name": "a", "kind": "remote"}]}
    mid = client.post("/api/missions", json=body).json()["id"]
    assert client.post(f"/api/missions/{mid}/start").status_code == 200
    try:
        live = check(openapi, client.get(f"/api/missions/{mid}"), "/api/missions/{mission_id}")
        assert MissionPublic.model_validate(live).status == "running"
        assert live["robots"][0]["state"] == "offline" and isinstance(live["robots"][0]["id"], int)
    finally:
        client.post(f"/api/missions/{mid}/stop")


def test_planners_are_the_registry(client):
    planners = {p["name"]: p for p in client.get("/api/planners").json()}
    assert list(planners) == list(PLANNERS)
    for name, spec in PLANNERS.items():
        assert planners[name]["live"] is spec.live
        assert planners[name]["layers"] == spec.layers
        assert set(planners[name]["options"]) <= OPTION_FIELDS
    augmented = planners["augmented-frontier"]
    assert augmented["live"] is False
    assert augmented["not_live_reason"] == PLANNERS["augmented-frontier"].not_live_reason
    assert "vantage explore" in augmented["not_live_reason"]
    assert all(p["not_live_reason"] is None for p in planners.values() if p["live"])


def test_planners_need_the_api_key(start_server):
    server = start_server({"VANTAGE_API_KEY": "planner-key"})
    assert httpx.get(f"{server.url}/api/planners").status_code == 401
    keyed = httpx.get(f"{server.url}/api/planners", headers={"Authorization": "Bearer planner-key"})
    assert keyed.status_code == 200 and len(keyed.json()) == len(PLANNERS)
