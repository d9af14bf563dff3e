"""One wording for a pydantic validation error inside a 422 the server raises itself (form fields, JSON parts)."""

from __future__ import annotations

from pydantic import ValidationError


def validation_message(exc: ValidationError, *, root: str = "body", max_errors: int | None = None) -> str:
    """'loc.path: message; ...' for each error (at most ``max_errors``); ``root`` names an empty location."""
    errors = exc.errors()[:max_errors] if max_errors is not None else exc.errors()
    return "; ".join(
        f"{'.'.join(str(p) for p in e.get('loc', ())) or root}: {e.get('msg', 'invalid')}" for e in errors
    )
