"""The HTTP API review's findings: batch size before validation, the 422's error cap, the
old-release key fallback, the header key's whitespace and
``Content-Encoding``, and the OpenAPI details."""

from __future__ import annotations

import gzip
import json
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

MAX_ERRORS = 50  # docs/api.md: a 422 lists the first 50 errors (service.api.errors.MAX_ERRORS)


def stored_keys(url: str) -> list[str]:
    engine = create_engine(url)
    with engine.connect() as conn:
        rows = conn.execute(text("SELECT key FROM idempotency ORDER BY created_at")).all()
    engine.dispose()
    return [r[0] for r in rows]


def events_count(url: str) -> int:
    engine = create_engine(url)
    with engine.connect() as conn:
        n = conn.execute(text("SELECT count(*) FROM events")).scalar_one()
    engine.dispose()
    return int(n)


# 1. a list over FDT_MAX_BATCH is a 413 before any item is validated; a 422 lists 50 errors


@pytest.mark.parametrize("path", ["/decide", "/learn"])
def test_an_invalid_list_over_the_batch_limit_is_a_413(make_client: Any, path: str) -> None:
    """Nine invalid items with a limit of 8 were a 422 listing every item's errors: the whole
    list was validated before its length was looked at."""
    client = make_client(max_batch=8)
    r = client.post(path, json=[{}] * 9)
    assert r.status_code == 413
    assert r.json() == {"detail": "batch of 9 exceeds FDT_MAX_BATCH (8)"}
    assert client.post(path, json=[{}] * 8).status_code == 422  # at the limit: validated


@pytest.mark.parametrize("path", ["/decide", "/learn"])
def test_a_422_lists_at_most_50_errors_and_says_how_many_more(make_client: Any, path: str) -> None:
    """100,000 ``{}`` items gave a 422 of 8 MB, one error per missing field of each."""
    client = make_client(max_batch=200)
    r = client.post(path, json=[{}] * 200)
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert len(detail) == MAX_ERRORS + 1
    assert all(e["loc"][:2] == ["body", 0] for e in detail[:1])
    last = detail[-1]
    assert last["type"] == "too_many_errors"
    assert last["loc"] == ["body"]
    total = last["ctx"]["total"]
    assert total >= 200
    assert last["ctx"]["listed"] == MAX_ERRORS
    assert last["msg"] == (
        f"{total - MAX_ERRORS} more errors not listed (the first {MAX_ERRORS} of {total} are)"
    )


def test_a_422_of_few_errors_lists_them_all(client: TestClient) -> None:
    r = client.post("/decide", json=[{}, {}])
    assert r.status_code == 422
    assert all(e["type"] != "too_many_errors" for e in r.json()["detail"])


# 2. the old-release fallback: header keys only, records stored before the cut-over only


def test_a_field_key_is_not_the_mojibake_of_another(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    """``order-é`` not found was looked up as ``order-Ã©`` (its UTF-8 bytes read as Latin-1):
    a key never used got the 409 of another key's body, or its answer (the event lost)."""
    first = client.post("/learn", json=bodies.experience(10.0, idempotency_key="order-Ã©"))
    assert first.status_code == 200
    other_body = client.post("/learn", json=bodies.experience(20.0, idempotency_key="order-é"))
    assert other_body.status_code == 200, other_body.text
    same_body = client.post("/learn", json=bodies.experience(10.0, idempotency_key="order-ë"))
    assert same_body.status_code == 200
    assert "idempotent-replayed" not in same_body.headers
    header = client.post(
        "/learn", json=bodies.experience(20.0), headers={"Idempotency-Key": "order-é".encode()}
    )
    assert header.headers.get("idempotent-replayed") == "true"  # the field's order-é: one key
    assert events_count(sqlite_url) == 3


def test_a_batch_item_key_is_not_the_mojibake_of_another(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    assert (
        client.post("/learn", json=[bodies.experience(idempotency_key="item-Ã©")]).status_code
        == 200
    )
    r = client.post("/learn", json=[bodies.experience(-5.0, idempotency_key="item-é")])
    assert r.status_code == 200, r.text
    assert "idempotent-replayed" not in r.headers
    assert events_count(sqlite_url) == 2


def test_a_header_key_stored_since_the_cut_over_stands_for_itself(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    """This release stores a header ``order-Ã©`` as itself: it is no old-release record."""
    mojibake = {"Idempotency-Key": "order-Ã©".encode()}
    assert client.post("/learn", json=bodies.experience(10.0), headers=mojibake).status_code == 200
    real = {"Idempotency-Key": "order-é".encode()}
    r = client.post("/learn", json=bodies.experience(20.0), headers=real)
    assert r.status_code == 200, r.text
    assert stored_keys(sqlite_url) == ["order-Ã©", "order-é"]
    batch = client.post("/learn", json=[bodies.experience(1.0)], headers=mojibake)
    assert batch.status_code == 409  # the batch's header key is the single's key: its own


REUSED = ": a new experience needs a new key; the same key is for a retry of the same body"


def test_the_409_names_where_the_key_came_from(client: TestClient, bodies: Any) -> None:
    """The 409 said "Idempotency-Key" for a key given in the field, or in a batch's header."""
    client.post("/learn", json=bodies.experience(idempotency_key="f"))
    field = client.post("/learn", json=bodies.experience(-9.0, idempotency_key="f"))
    assert (
        field.json()["detail"]
        == "the idempotency_key field 'f' was first used with a different body" + REUSED
    )
    client.post("/learn", json=bodies.experience(), headers={"Idempotency-Key": "h"})
    header = client.post("/learn", json=bodies.experience(-9.0), headers={"Idempotency-Key": "h"})
    assert header.json()["detail"] == (
        "the Idempotency-Key header 'h' was first used with a different body" + REUSED
    )
    item = client.post("/learn", json=[bodies.experience(-9.0, idempotency_key="f")])
    assert item.status_code == 409
    assert item.json()["detail"] == (
        "the idempotency_key of body[0] 'f' was first used with a different body" + REUSED
    )
    client.post("/learn", json=[bodies.experience()], headers={"Idempotency-Key": "b"})
    whole = client.post("/learn", json=[bodies.experience(1.0)], headers={"Idempotency-Key": "b"})
    assert whole.json()["detail"] == (
        "the batch's Idempotency-Key header 'b' was first used with a different body: a new "
        "batch needs a new key; the same key is for a retry of the same body"
    )


# 3. spaces and tabs around the header's value are not part of the key


def test_whitespace_around_the_header_key_is_not_part_of_it(
    client: TestClient, bodies: Any, sqlite_url: str
) -> None:
    """``Idempotency-Key: k-1 `` was stored as ``"k-1 "``, another key than the field's."""
    body = bodies.experience()
    first = client.post("/learn", json=body, headers={"Idempotency-Key": "k-1 \t"})
    assert first.status_code == 200
    assert stored_keys(sqlite_url) == ["k-1"]
    again = client.post("/learn", json={**body, "idempotency_key": "k-1"})
    assert again.headers.get("idempotent-replayed") == "true"
    spaces = client.post("/learn", json=body, headers={"Idempotency-Key": "  k-1  "})
    assert spaces.headers.get("idempotent-replayed") == "true"
    for blank in (" \t ", "  "):
        r = client.post("/learn", json=body, headers={"Idempotency-Key": blank})
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["header", "Idempotency-Key"]
    inner = client.post("/learn", json=body, headers={"Idempotency-Key": "k\t1"})
    assert inner.status_code == 422  # a control character inside the key, as in the field


# 5. Content-Encoding: the service decodes none


@pytest.mark.parametrize("path", ["/decide", "/learn", "/kbs"])
def test_a_compressed_body_is_a_415_naming_the_coding(
    client: TestClient, bodies: Any, path: str
) -> None:
    """A gzip body was a 400 "not UTF-8"; plain JSON labelled gzip was accepted."""
    body = {"/decide": bodies.percept(), "/learn": bodies.experience(), "/kbs": {"name": "z"}}[path]
    raw = json.dumps(body).encode()
    for content, coding in ((gzip.compress(raw), "gzip"), (raw, "gzip"), (raw, "br, identity")):
        r = client.post(
            path,
            content=content,
            headers={"content-type": "application/json", "content-encoding": coding},
        )
        assert r.status_code == 415, (coding, r.text)
        named = coding.split(",")[0]
        assert r.json()["detail"] == (
            f"Content-Encoding {named!r} is not supported: send the body uncompressed (identity)"
        )
        assert r.headers["accept-encoding"] == "identity"
    for coding in ("identity", "utf-8", "json"):  # no compression named: as before
        plain = client.post(
            path,
            content=raw,
            headers={"content-type": "application/json", "content-encoding": coding},
        )
        assert plain.status_code in (200, 201), (coding, plain.text)


# 6. /openapi.json


def test_openapi_details(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    paths, schemas = doc["paths"], doc["components"]["schemas"]
    for path in ("/decide", "/learn"):
        assert "FDT_MAX_BATCH" in paths[path]["post"]["responses"]["413"]["description"]
        assert "415" in paths[path]["post"]["responses"]
    (header,) = [p for p in paths["/learn"]["post"]["parameters"] if p["in"] == "header"]
    assert header["schema"]["maxLength"] == 200
    (example,) = schemas["RulesDiffOut"]["examples"]
    for change in example["changed"] + example["added"]:
        assert change["after"].startswith("R1: IF TRUE THEN turn is TSL  [cover ")
    assert schemas["RollbackIn"]["examples"] == [{"to_version": 0}]
    assert "current version" in schemas["RollbackIn"]["properties"]["to_version"]["description"]
    params = {p["name"]: p for p in paths["/rules/{world}/diff"]["get"]["parameters"]}
    assert params["from"]["schema"]["examples"] == [1]
