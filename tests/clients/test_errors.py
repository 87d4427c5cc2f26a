"""The exception hierarchy and how error answers and transport failures map onto it."""

from __future__ import annotations

import builtins

import httpx
import pytest

from clients import errors

REQUEST = httpx.Request("POST", "http://fdt.test/decide")


@pytest.mark.parametrize(
    ("status", "kind"),
    [
        (400, errors.BadRequestError),
        (401, errors.AuthenticationError),
        (403, errors.PermissionDeniedError),
        (404, errors.NotFoundError),
        (405, errors.BadRequestError),
        (409, errors.ConflictError),
        (413, errors.PayloadTooLargeError),
        (422, errors.UnprocessableError),
        (429, errors.RateLimitError),
        (500, errors.ServerError),
        (503, errors.ServerError),
        (599, errors.ServerError),
    ],
)
def test_each_status_has_its_class(status: int, kind: type[errors.APIError]) -> None:
    assert errors.error_class(status) is kind
    assert issubclass(kind, errors.APIError)
    assert issubclass(kind, errors.BadRequestError if status < 500 else errors.ServerError)
    assert issubclass(kind, errors.FDTError)


def test_messages_come_from_the_detail() -> None:
    listed = errors.api_error(
        httpx.Response(
            422,
            json={
                "detail": [
                    {"loc": ["body", 1, "action"], "msg": "bad action", "type": "value_error"},
                    {"msg": "no location"},
                    "odd",
                ]
            },
            request=REQUEST,
        )
    )
    plain = errors.api_error(httpx.Response(404, json={"detail": "no kb"}, request=REQUEST))
    empty = errors.api_error(httpx.Response(502, content=b"", request=REQUEST))

    assert listed.message == "body.1.action: bad action; no location; odd"
    assert isinstance(listed, errors.UnprocessableError)
    assert len(listed.errors) == 2
    assert (plain.message, plain.detail) == ("no kb", "no kb")
    assert (empty.message, empty.body) == ("Bad Gateway", "")


@pytest.mark.parametrize(
    ("cause", "kind"),
    [
        (httpx.ConnectError("refused", request=REQUEST), errors.TransportError),
        (httpx.RemoteProtocolError("reset", request=REQUEST), errors.TransportError),
        (httpx.ReadTimeout("slow", request=REQUEST), errors.TimeoutError),
        (httpx.PoolTimeout("busy"), errors.TimeoutError),
    ],
)
def test_transport_errors_are_wrapped(cause: httpx.TransportError, kind: type) -> None:
    wrapped = errors.transport_error(cause)

    assert type(wrapped) is kind
    sent_to = "" if isinstance(cause, httpx.PoolTimeout) else " for POST http://fdt.test/decide"
    assert str(wrapped) == f"{type(cause).__name__}: {cause}{sent_to}"
    assert wrapped.request is (None if isinstance(cause, httpx.PoolTimeout) else REQUEST)
    assert isinstance(wrapped, builtins.TimeoutError) is (kind is errors.TimeoutError)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"message": "API rate limit exceeded"}, "API rate limit exceeded"),  # a gateway's
        ({"error": "upstream connect error"}, "upstream connect error"),
        ({"title": "Too busy", "status": 503}, "Too busy"),  # RFC 9457, without detail
        ({"detail": {"msg": "busy", "code": 7}}, "busy"),
        ({"detail": None, "message": "draining"}, "draining"),
        ({"error": {"code": 7}}, "Too Many Requests"),  # no message to take
    ],
)
def test_a_json_error_body_not_the_services_keeps_its_message(body: object, message: str) -> None:
    """Only the service's ``detail`` was read: a gateway's 429 ``{"message": ...}`` said
    ``HTTP 429: Too Many Requests``, its own words only in ``.body``."""
    error = errors.api_error(httpx.Response(429, json=body, request=REQUEST))

    assert error.message == message
    assert str(error) == f"HTTP 429: {message}"
    assert error.body == body
