"""Pydantic schemas of access control: sign-in, users, tokens."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, Field

from server.ids import Text

Role = Literal["viewer", "engineer", "operator", "admin"]
TokenRole = Literal["viewer", "engineer", "operator", "admin", "worker"]
USER_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._@-]{0,63}$"


class LoginBody(BaseModel):
    username: Text = Field(max_length=64)
    password: Text = Field(max_length=1024)


class Me(BaseModel):
    """The caller: user, effective role, and how it authenticated."""

    user_id: int
    user: str
    role: TokenRole
    via: Literal["session", "token"]
    rig_name: str | None = None
    csrf_token: str | None = Field(
        default=None, description="for a browser session: send it as X-CSRF-Token on every change"
    )


class UserCreate(BaseModel):
    name: str = Field(pattern=USER_NAME_PATTERN)
    role: Role
    password: Text | None = Field(default=None, max_length=1024, description="None: tokens only")


class UserUpdate(BaseModel):
    role: Role | None = None
    active: bool | None = Field(default=None, description="false: every session and token stops working")
    password: Text | None = Field(default=None, max_length=1024)


class UserRead(BaseModel):
    id: int
    name: str
    role: Role
    active: bool
    has_password: bool
    created_at: datetime
    created_by: str | None


class UserList(BaseModel):
    items: list[UserRead]
    total: int
    offset: int
    limit: int


class TokenCreate(BaseModel):
    user: str = Field(pattern=USER_NAME_PATTERN, description="owner (user name)")
    role: TokenRole | None = Field(
        default=None, description="at most the owner's role; default the owner's (worker with a rig)"
    )
    rig: Text | None = Field(default=None, max_length=200, description="a worker token for this rig (name)")
    name: Text = Field(default="", max_length=200, description="what the token is for")
    expires_in_days: float | None = Field(default=None, gt=0, le=3650)


class TokenRead(BaseModel):
    id: int
    prefix: str
    name: str
    user: str
    role: TokenRole
    rig_name: str | None
    created_at: datetime
    expires_at: datetime | None
    revoked_at: datetime | None


class TokenCreated(TokenRead):
    token: str = Field(description="the secret: shown once, stored only as a hash")


class TokenList(BaseModel):
    items: list[TokenRead]
    total: int
    offset: int
    limit: int
