"""Settings of one C2 server: size caps, failure handling, stream, security.

Every limit a client can run into lives here, so the schema, the checks and the
documentation agree. :class:`ServerSettings` is immutable; the CLI and the tests
build one with :func:`dataclasses.replace`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from swarmsearch.errors import SwarmSearchError

#: Host names a loopback server answers to (anything else may be DNS rebinding).
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1", "[::1]")
ROLES = ("viewer", "operator")
SAFE_ACTIONS = ("hold", "rtl")


@dataclasses.dataclass(frozen=True)
class Operator:
    """A named API token and what it may do (``viewer`` reads, ``operator`` commands)."""

    name: str
    token: str
    role: str = "operator"

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise SwarmSearchError(f"token {self.name!r}: role must be one of {ROLES}")
        if len(self.token) < 8:
            raise SwarmSearchError(f"token {self.name!r}: use at least 8 characters")
        if not self.name or len(self.name) > 64:
            raise SwarmSearchError("a token needs a name of 1 to 64 characters")


@dataclasses.dataclass(frozen=True)
class ServerSettings:
    """Limits and policies of one server.

    Attributes
    ----------
    max_nodes
        Largest instance (nodes) a mission may have; also bounds GeoJSON grids, which
        are estimated from the area before any grid is built.
    max_uavs
        Largest fleet of a mission (at creation and after UAVs join).
    max_missions
        Missions kept by one server (finished ones count).
    max_name
        Longest mission name.
    max_body_bytes
        Largest request body; a bigger one is refused with 413 before it is parsed.
    fail_limit
        Consecutive failed steps of a mission before its fleet is commanded to
        ``safe_action``; every failed step marks the mission ``degraded``.
    safe_action
        ``hold`` or ``rtl``: what every airborne UAV of a failing mission is told to do.
    allowed_hosts
        ``Host`` header values accepted (``*`` accepts any); defaults to the loopback
        names, which defeats DNS rebinding against a loopback server.
    allowed_origins
        Extra browser origins (``https://host:port``) allowed besides the server's own.
    auth_failures, auth_window
        At most ``auth_failures`` failed authentications per client address in
        ``auth_window`` seconds; further requests get 429 until the window passes.
    stream_queue
        Messages buffered per stream client; a client that falls this far behind gets
        a ``lag`` notice and a fresh snapshot instead of the missed messages.
    send_timeout
        Seconds one stream send may take before the client is treated as lagging.
    stream_replay
        Messages per mission kept for clients resuming from a sequence number.
    plan_workers
        Replans computed at once in the background (outside every lock).
    plan_in
        ``process`` (default): replans are computed in worker processes, so a planner
        that holds the GIL cannot slow the ticks of other missions; ``thread``:
        in worker threads of the server (cheaper, lets tests patch the planner).
    """

    max_nodes: int = 5000
    max_uavs: int = 64
    max_missions: int = 200
    max_name: int = 200
    max_body_bytes: int = 2_000_000
    fail_limit: int = 5
    safe_action: str = "hold"
    allowed_hosts: tuple[str, ...] = LOOPBACK_HOSTS
    allowed_origins: tuple[str, ...] = ()
    auth_failures: int = 10
    auth_window: float = 60.0
    stream_queue: int = 64
    send_timeout: float = 5.0
    stream_replay: int = 512
    plan_workers: int = 2
    plan_in: str = "process"
    operators: tuple[Operator, ...] = ()

    def __post_init__(self) -> None:
        if self.plan_in not in ("process", "thread"):
            raise SwarmSearchError("plan_in: choose from process, thread")
        if self.safe_action not in SAFE_ACTIONS:
            raise SwarmSearchError(f"safe action: choose from {', '.join(SAFE_ACTIONS)}")
        for name in ("max_nodes", "max_uavs", "max_missions", "max_name", "max_body_bytes"):
            if getattr(self, name) < 1:
                raise SwarmSearchError(f"{name}: must be at least 1")
        for name in ("fail_limit", "auth_failures", "stream_queue", "plan_workers"):
            if getattr(self, name) < 1:
                raise SwarmSearchError(f"{name}: must be at least 1")
        if not self.send_timeout > 0 or not self.auth_window > 0:
            raise SwarmSearchError("send_timeout and auth_window must be positive")
        names = [o.name for o in self.operators]
        tokens = [o.token for o in self.operators]
        if len(set(names)) != len(names) or len(set(tokens)) != len(tokens):
            raise SwarmSearchError("operator tokens: names and tokens must be unique")

    @property
    def auth(self) -> bool:
        """Whether the API needs a token."""
        return bool(self.operators)


def operators_from(data: object) -> tuple[Operator, ...]:
    """Operators from a tokens file's JSON: ``[{"name": ..., "token": ..., "role": ...}]``."""
    if not isinstance(data, list) or not data:
        raise SwarmSearchError('tokens file: expected a list of {"name", "token", "role"}')
    out = []
    for i, entry in enumerate(data):
        if not isinstance(entry, Mapping) or not set(entry) <= {"name", "token", "role"}:
            raise SwarmSearchError(f"tokens file: entry {i + 1} needs name, token and role")
        name, token, role = entry.get("name"), entry.get("token"), entry.get("role", "operator")
        if not all(isinstance(v, str) for v in (name, token, role)):
            raise SwarmSearchError(f"tokens file: entry {i + 1}: name, token, role are strings")
        out.append(Operator(str(name), str(token), str(role)))
    return tuple(out)
