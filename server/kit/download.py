"""A file a service hands to a route to send: bytes, a stream of bytes, or a temporary file."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from fastapi import Response
from fastapi.responses import FileResponse, StreamingResponse
from starlette.background import BackgroundTask


@dataclass(frozen=True)
class Download:
    """``content``: bytes, an iterator of byte chunks (streamed), or a temporary file deleted once sent."""

    content: bytes | Iterator[bytes] | Path
    media_type: str
    filename: str


def download_response(download: Download) -> Response:
    """The HTTP response for a download, offered as an attachment named ``download.filename``."""
    if isinstance(download.content, Path):
        return FileResponse(
            download.content,
            media_type=download.media_type,
            filename=download.filename,
            background=BackgroundTask(download.content.unlink, missing_ok=True),
        )
    headers = {"Content-Disposition": f'attachment; filename="{download.filename}"'}
    if isinstance(download.content, bytes):
        return Response(download.content, media_type=download.media_type, headers=headers)
    return StreamingResponse(download.content, media_type=download.media_type, headers=headers)
