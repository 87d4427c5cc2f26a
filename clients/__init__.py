"""Typed Python client of the FDT Navigator service (sync :class:`FDTClient`, asyncio
:class:`AsyncFDTClient`), see docs/client.md.

>>> from clients import FDTClient
>>> with FDTClient("http://127.0.0.1:8000", token="secret") as fdt:  # doctest: +SKIP
...     decision = fdt.decide({"sensors": [0, 12, 800, 640, 3, 0], "goal_angle": 30.0})
"""

from __future__ import annotations

from clients._async_client import AsyncFDTClient
from clients._calls import RulesFormat
from clients._client import FDTClient
from clients._retry import RetryPolicy
from clients._session import (
    DEFAULT_BASE_URL,
    DEFAULT_TIMEOUT,
    SLOW_TIMEOUT,
    ClientOptions,
    check_token,
)
from clients._version import USER_AGENT, __version__
from clients.errors import (
    APIError,
    AuthenticationError,
    BadRequestError,
    ClientClosedError,
    ConflictError,
    EventLoopError,
    FDTError,
    NotFoundError,
    PartlyStoredError,
    PayloadTooLargeError,
    PermissionDeniedError,
    RateLimitError,
    ServerError,
    TimeoutError,
    TransportError,
    UnexpectedResponseError,
    UnprocessableError,
    ValidationError,
    partly_stored,
)
from clients.models import (
    Decision,
    DecisionRecord,
    Experience,
    FiredRule,
    Health,
    KnowledgeBaseInfo,
    LearnResult,
    Outcome,
    Percept,
    Point,
    Pose,
    Readiness,
    RecordedPercept,
    RuleChange,
    RulesDiff,
    WorldsOverview,
    WorldSummary,
)

__all__ = [
    "DEFAULT_BASE_URL",
    "DEFAULT_TIMEOUT",
    "SLOW_TIMEOUT",
    "USER_AGENT",
    "APIError",
    "AsyncFDTClient",
    "AuthenticationError",
    "BadRequestError",
    "ClientClosedError",
    "ClientOptions",
    "ConflictError",
    "Decision",
    "DecisionRecord",
    "EventLoopError",
    "Experience",
    "FDTClient",
    "FDTError",
    "FiredRule",
    "Health",
    "KnowledgeBaseInfo",
    "LearnResult",
    "NotFoundError",
    "Outcome",
    "PartlyStoredError",
    "PayloadTooLargeError",
    "Percept",
    "PermissionDeniedError",
    "Point",
    "Pose",
    "RateLimitError",
    "Readiness",
    "RecordedPercept",
    "RetryPolicy",
    "RuleChange",
    "RulesDiff",
    "RulesFormat",
    "ServerError",
    "TimeoutError",
    "TransportError",
    "UnexpectedResponseError",
    "UnprocessableError",
    "ValidationError",
    "WorldSummary",
    "WorldsOverview",
    "__version__",
    "check_token",
    "partly_stored",
]
