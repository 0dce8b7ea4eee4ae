"""Patients, scores, calibrations, models; error body, size limit, CORS."""

from __future__ import annotations

import json
import math

import httpx

from myoreach.storage import ClassifierModel

from .conftest import LiveServer


def _err(r: httpx.Response, status: int) -> dict:
    assert r.status_code == status, r.text
    body = r.json()
    assert set(body) == {"error"}
    assert body["error"]["status"] == status
    assert isinstance(body["error"]["code"], str) and body["error"]["message"]
    return body["error"]


def test_create_read_update_patient(clin: httpx.Client) -> None:
    r = clin.post(
        "/api/v1/patients",
        json={
            "code": "PT-100",
            "age": 63,
            "sex": "male",
            "height_cm": 172.0,
            "weight_kg": 70.5,
            "affected_side": "left",
            "diagnosis": "ischaemic stroke",
            "scores": [{"instrument": "FMA-UE", "value": 31, "date": "2026-02-01"}],
        },
    )
    assert r.status_code == 201, r.text
    p = r.json()
    assert p["code"] == "PT-100" and p["age"] == 63 and p["affected_side"] == "left"
    assert p["scores"] == [
        {"id": p["scores"][0]["id"], "instrument": "FMA-UE", "value": 31.0, "date": "2026-02-01"}
    ]
    assert p["created_at"].endswith("Z") or "+00:00" in p["created_at"]
    pid = p["id"]
    assert clin.get(f"/api/v1/patients/{pid}").json() == p
    r = clin.patch(f"/api/v1/patients/{pid}", json={"weight_kg": 69.0, "notes": "week 2"})
    assert r.status_code == 200
    assert r.json()["weight_kg"] == 69.0 and r.json()["notes"] == "week 2"
    assert r.json()["age"] == 63  # untouched
    r = clin.post(
        f"/api/v1/patients/{pid}/scores",
        json={"instrument": "FMA-UE", "value": 35, "date": "2026-03-01"},
    )
    assert r.status_code == 201
    scores = clin.get(f"/api/v1/patients/{pid}/scores").json()
    assert [s["value"] for s in scores] == [31.0, 35.0]


def test_duplicate_code_conflict_changes_nothing(clin: httpx.Client) -> None:
    assert clin.post("/api/v1/patients", json={"code": "DUP-1", "age": 50}).status_code == 201
    before = clin.get("/api/v1/patients", params={"limit": 1}).json()["total"]
    assert "already exists" in _err(
        clin.post("/api/v1/patients", json={"code": "DUP-1", "age": 51}), 409
    )["message"]
    assert clin.get("/api/v1/patients", params={"limit": 1}).json()["total"] == before


def test_validation_errors(clin: httpx.Client) -> None:
    e = _err(clin.post("/api/v1/patients", json={"code": "bad code!", "age": -3}), 422)
    locs = {tuple(d["loc"]) for d in e["detail"]}
    assert ("body", "code") in locs and ("body", "age") in locs
    assert all("input" not in d for d in e["detail"])  # submitted values are not echoed
    _err(clin.post("/api/v1/patients", json={"code": "X1", "name": "Jane Doe"}), 422)
    # The services layer's rules answer through the same error body (nothing written).
    assert "sex" in _err(clin.patch("/api/v1/patients/1", json={"sex": None}), 422)["message"]


def test_pagination(clin: httpx.Client) -> None:
    for i in range(7):
        assert clin.post("/api/v1/patients", json={"code": f"PAGE-{i}"}).status_code == 201
    total = clin.get("/api/v1/patients", params={"limit": 1}).json()["total"]
    assert total >= 7
    seen: list[int] = []
    offset = 0
    while True:
        page = clin.get("/api/v1/patients", params={"offset": offset, "limit": 3}).json()
        assert page["total"] == total and page["limit"] == 3 and page["offset"] == offset
        assert len(page["items"]) <= 3
        if not page["items"]:
            break
        seen += [p["id"] for p in page["items"]]
        offset += 3
    assert len(seen) == total and seen == sorted(set(seen))
    _err(clin.get("/api/v1/patients", params={"limit": 0}), 422)
    _err(clin.get("/api/v1/patients", params={"limit": 201}), 422)


def test_not_found_is_404_with_error_body(clin: httpx.Client) -> None:
    for path in (
        "/api/v1/patients/999999",
        "/api/v1/sessions/999999",
        "/api/v1/patients/999999/progress",
        "/api/v1/sessions/999999/trials",
    ):
        assert _err(clin.get(path), 404)["code"] == "not_found"
    _err(clin.get("/api/v1/nowhere"), 404)


def test_calibrations(clin: httpx.Client) -> None:
    pid = clin.post("/api/v1/patients", json={"code": "CAL-1"}).json()["id"]
    names = ["biceps_brachii", "triceps_brachii"]
    _err(
        clin.post(
            f"/api/v1/patients/{pid}/calibrations",
            json={"mvc": [1e-3], "channel_names": names, "fs": 2000},
        ),
        422,
    )
    r = clin.post(
        f"/api/v1/patients/{pid}/calibrations",
        json={"mvc": [1e-3, 2e-3], "channel_names": names, "fs": 2000},
    )
    assert r.status_code == 201
    cals = clin.get(f"/api/v1/patients/{pid}/calibrations").json()
    assert [c["mvc"] for c in cals] == [[1e-3, 2e-3]] and cals[0]["channel_names"] == names
    assert cals[0]["estimated_channels"] == []  # all measured unless said otherwise
    # estimated channels must be distinct names of the calibration's channels
    for bad in (["deltoid"], ["triceps_brachii", "triceps_brachii"]):
        body = {"mvc": [1e-3, 2e-3], "channel_names": names, "fs": 2000, "estimated_channels": bad}
        assert (
            "estimated_channels"
            in _err(clin.post(f"/api/v1/patients/{pid}/calibrations", json=body), 422)["message"]
        )
    body = {"mvc": [1e-3, 4e-4], "channel_names": names, "fs": 2000,
            "estimated_channels": ["triceps_brachii"]}  # fmt: skip
    assert clin.post(f"/api/v1/patients/{pid}/calibrations", json=body).status_code == 201
    cals = clin.get(f"/api/v1/patients/{pid}/calibrations").json()
    assert len(cals) == 2 and cals[0]["estimated_channels"] == ["triceps_brachii"]


def test_models_list_and_activate(live: LiveServer, clin: httpx.Client) -> None:
    pid = clin.post("/api/v1/patients", json={"code": "MOD-1"}).json()["id"]
    ids = []
    with live.db() as db:
        for arch, active in (("mlcnn", True), ("cnn", False)):
            m = ClassifierModel(
                patient_id=pid,
                region="M",
                architecture=arch,
                channel_names=["a"],
                fs=2000.0,
                window=450,
                increment=50,
                classes=list(range(9)),
                artifact_path=f"/m/{arch}.pt",
                active=active,
                accuracies={"val": 0.97},
            )
            db.add(m)
            db.flush()
            ids.append(m.id)
        db.commit()
    page = clin.get("/api/v1/models", params={"patient_id": pid}).json()
    assert page["total"] == 2
    assert "artifact_path" not in page["items"][0]  # server paths are not exposed
    active = clin.get("/api/v1/models/active", params={"patient_id": pid}).json()
    assert [m["id"] for m in active] == [ids[0]]
    r = clin.post(f"/api/v1/models/{ids[1]}/activate")
    assert r.status_code == 200 and r.json()["active"] is True
    active = clin.get("/api/v1/models/active", params={"patient_id": pid}).json()
    assert [m["id"] for m in active] == [ids[1]]


def test_body_size_limit(clin: httpx.Client, live: LiveServer) -> None:
    big = "x" * (live.settings.max_body_bytes + 10)
    before = clin.get("/api/v1/patients", params={"limit": 1}).json()["total"]
    e = _err(
        clin.post(
            "/api/v1/patients",
            content=f'{{"code":"BIG","notes":"{big}"}}',
            headers={"content-type": "application/json"},
        ),
        413,
    )
    assert "larger" in e["message"]

    def chunks():  # no content-length: streamed body is counted
        for _ in range(live.settings.max_body_bytes // 1000 + 5):
            yield b" " * 1000

    _err(
        clin.post(
            "/api/v1/patients", content=chunks(), headers={"content-type": "application/json"}
        ),
        413,
    )
    assert clin.get("/api/v1/patients", params={"limit": 1}).json()["total"] == before


def test_cors_closed_by_default(live: LiveServer) -> None:
    with live.client() as c:
        r = c.options(
            "/api/v1/patients",
            headers={"Origin": "https://evil.example", "Access-Control-Request-Method": "GET"},
        )
        assert "access-control-allow-origin" not in r.headers
        r = c.get("/api/v1/health", headers={"Origin": "https://evil.example"})
        assert "access-control-allow-origin" not in r.headers


def test_docs_served(live: LiveServer) -> None:
    with live.client() as c:
        assert c.get("/docs").status_code == 200
        spec = c.get("/openapi.json").json()
    assert (
        spec["components"]["securitySchemes"]["OAuth2PasswordBearer"]["flows"]["password"][
            "tokenUrl"
        ]
        == "/api/v1/auth/token"
    )
    assert "ErrorBody" in spec["components"]["schemas"]


def test_a_calibration_must_hold_physical_values_and_a_refused_one_stores_nothing(
    clin: httpx.Client,
) -> None:
    """MVC references are finite, positive volts (≤ 10 V); channel names are short plain
    names. Each refusal is a 422 naming the field, and nothing is stored."""
    pid = clin.post("/api/v1/patients", json={"code": "CAL-BAD"}).json()["id"]
    path = f"/api/v1/patients/{pid}/calibrations"
    names = ["biceps_brachii", "triceps_brachii"]
    for bad in (math.nan, math.inf, -math.inf, 0.0, -1e-3, 11.0):
        body = {"mvc": [1e-3, bad], "channel_names": names, "fs": 2000}
        raw = json.dumps(body)  # NaN and Infinity as a careless client writes them
        err = _err(clin.post(path, content=raw, headers={"Content-Type": "application/json"}), 422)
        assert [d["loc"] for d in err["detail"]] == [["body", "mvc", "1"]], (bad, err)
    for bad_name in ("x" * 65, "", "biceps<script>"):
        body = {"mvc": [1e-3, 2e-3], "channel_names": [names[0], bad_name], "fs": 2000}
        err = _err(clin.post(path, json=body), 422)
        assert err["detail"][0]["loc"] == ["body", "channel_names", "1"]
    assert clin.get(path).json() == []


def test_every_answer_forbids_caching_and_sniffing(live: LiveServer, clin: httpx.Client) -> None:
    pid = clin.post("/api/v1/patients", json={"code": "HDR-1"}).json()["id"]
    with live.client() as anonymous:
        answers = [
            clin.get(f"/api/v1/patients/{pid}"),  # patient data
            clin.get(f"/api/v1/patients/{pid + 999}"),  # 404
            clin.post("/api/v1/patients", json={"code": ""}),  # 422
            anonymous.get(f"/api/v1/patients/{pid}"),  # 401
            anonymous.get("/api/v1/health"),
        ]
    assert [r.status_code for r in answers] == [200, 404, 422, 401, 200]
    for r in answers:
        assert r.headers["cache-control"] == "no-store", r.url
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["x-frame-options"] == "DENY"
        assert r.headers["referrer-policy"] == "no-referrer"


def test_a_foreign_host_name_is_refused(live: LiveServer) -> None:
    """DNS rebinding: a page of evil.example whose name resolves to 127.0.0.1 reaches the
    port, but its requests carry its own Host, which the API refuses."""
    port = httpx.URL(live.url).port
    with live.client() as c:
        assert c.get("/api/v1/health", headers={"Host": f"evil.example:{port}"}).status_code == 400
        assert c.get("/api/v1/health", headers={"Host": f"localhost:{port}"}).status_code == 200
        assert c.get("/api/v1/health").status_code == 200  # 127.0.0.1


def test_an_archived_patient_is_listed_on_request_and_gets_no_new_session(
    clin: httpx.Client,
) -> None:
    pid = clin.post("/api/v1/patients", json={"code": "ARCH-1", "consent": {
        "given_on": "2026-12-01"}}).json()["id"]  # fmt: skip
    sid = clin.post("/api/v1/sessions", json={"patient_id": pid, "mode": "open-loop",
                                              "path": "circle"}).json()["id"]  # fmt: skip
    r = clin.post(f"/api/v1/patients/{pid}/archive")
    assert r.status_code == 409 and f"session {sid}" in r.json()["error"]["message"]
    assert clin.post(f"/api/v1/sessions/{sid}/stop").status_code == 200
    r = clin.post(f"/api/v1/patients/{pid}/archive")
    assert r.status_code == 200, r.text
    assert r.json()["archived_at"] is not None and r.json()["archived_by"] == "clin"
    assert clin.post(f"/api/v1/patients/{pid}/archive").status_code == 409

    def listed(**params: object) -> set[int]:
        items = clin.get("/api/v1/patients", params={"limit": 200, **params}).json()["items"]
        return {p["id"] for p in items}

    assert pid not in listed() and pid in listed(archived="true")
    assert clin.get(f"/api/v1/patients/{pid}").json()["code"] == "ARCH-1"  # still readable
    r = clin.post("/api/v1/sessions", json={"patient_id": pid, "mode": "open-loop",
                                            "path": "circle"})  # fmt: skip
    assert r.status_code == 409 and "is archived" in r.json()["error"]["message"]
    r = clin.post(f"/api/v1/patients/{pid}/restore")
    assert r.status_code == 200 and r.json()["archived_at"] is None
    assert pid in listed()
    assert clin.post(f"/api/v1/patients/{pid}/restore").status_code == 409
