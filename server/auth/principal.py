"""Who is making a request (a signed-in user, an API token, or a rig's worker) and the role order."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

# viewer < engineer < operator < admin: each role may do what the roles below it may.
ROLE_RANK = {"viewer": 1, "engineer": 2, "operator": 3, "admin": 4}
WORKER = "worker"  # a rig-bound token: the worker protocol for its rig, plus reading


@dataclass(frozen=True)
class Principal:
    """The authenticated caller. role: viewer..admin, or "worker" (then rig_name is set)."""

    user_id: int
    user_name: str
    role: str
    via: Literal["session", "token"]
    token_id: int | None = None
    session_id: int | None = None
    rig_name: str | None = None
    client: str = ""

    @property
    def is_worker(self) -> bool:
        return self.role == WORKER

    def at_least(self, role: str) -> bool:
        """A person (never a worker token) whose role is `role` or above."""
        return not self.is_worker and ROLE_RANK[self.role] >= ROLE_RANK[role]

    @property
    def label(self) -> str:
        """How the audit log and `created_by` fields name this caller."""
        if self.is_worker:
            return f"worker:{self.rig_name} (token {self.token_id} of {self.user_name})"
        if self.via == "session" or self.token_id is None:
            return self.user_name
        return f"{self.user_name} (token {self.token_id})"


def system_principal(name: str) -> Principal:
    """The server acting on its own behalf (the demo's seed data): no user, no token, never from a request."""
    return Principal(user_id=0, user_name=name, role="admin", via="token")


def lower_role(a: str, b: str) -> str:
    return a if ROLE_RANK[a] <= ROLE_RANK[b] else b
