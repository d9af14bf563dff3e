"""Streaming multipart upload: write the file part to an anonymous temporary file as it arrives and
hash it, collect small form fields. The size cap (413 with or without Content-Length) is
`server.body_limit`'s: routes reading uploads with this are marked `@upload_endpoint`.

The client's file name is kept only as text (its extension picks the reader); it never
becomes a path.
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import dataclass, field
from pathlib import PurePosixPath, PureWindowsPath
from typing import Any

from python_multipart.exceptions import MultipartParseError
from python_multipart.multipart import MultipartParser, parse_options_header
from starlette.requests import ClientDisconnect, Request

from server.errors import BadInput, UnsupportedMedia

MAX_FIELD_BYTES = 64 * 1024
MAX_FIELDS = 50


@dataclass
class UploadedFile:
    """The spooled file part: ``file`` is positioned at 0 after parsing; close it when done."""

    file: Any
    filename: str
    size_bytes: int
    sha256: str


@dataclass
class UploadForm:
    file: UploadedFile | None
    fields: dict[str, str] = field(default_factory=dict)

    def close(self) -> None:
        if self.file is not None:
            self.file.file.close()


def safe_filename(raw: str) -> str:
    """Last path component of a client file name (POSIX or Windows separators), printable, <= 255 chars."""
    name = PureWindowsPath(PurePosixPath(raw).name).name
    name = "".join(ch for ch in name if ch.isprintable()).strip()
    return name[-255:] or "upload"


class _Collector:
    """python-multipart callbacks: one file part named ``file`` plus text fields."""

    def __init__(self) -> None:
        self.fields: dict[str, str] = {}
        self.file: UploadedFile | None = None
        self._header_field = b""
        self._header_value = b""
        self._headers: dict[bytes, bytes] = {}
        self._name: str | None = None
        self._is_file = False
        self._buf = bytearray()
        self._spool: Any = None
        self._hash: Any = None
        self._size = 0
        self._filename = ""

    # header callbacks
    def on_part_begin(self) -> None:
        self._headers = {}
        self._name = None
        self._is_file = False
        self._buf = bytearray()

    def on_header_field(self, data: bytes, start: int, end: int) -> None:
        self._header_field += data[start:end]

    def on_header_value(self, data: bytes, start: int, end: int) -> None:
        self._header_value += data[start:end]

    def on_header_end(self) -> None:
        self._headers[self._header_field.strip().lower()] = self._header_value
        self._header_field = b""
        self._header_value = b""

    def on_headers_finished(self) -> None:
        disposition, options = parse_options_header(self._headers.get(b"content-disposition", b""))
        if disposition != b"form-data" or b"name" not in options:
            raise BadInput("multipart part without a form-data name")
        self._name = options[b"name"].decode("utf-8", "replace")
        if b"filename" in options:
            if self._name != "file":
                raise BadInput(f"unexpected file field {self._name!r}; send the recording as 'file'")
            if self.file is not None or self._spool is not None:
                raise BadInput("send exactly one file")
            self._is_file = True
            self._filename = safe_filename(options[b"filename"].decode("utf-8", "replace"))
            # An anonymous temporary file (unlinked at creation: nothing named on disk can be left
            # behind). A real file, not SpooledTemporaryFile: asammdf and numpy take it directly.
            # Closed by UploadForm.close(), or in discard() on any failure.
            self._spool = tempfile.TemporaryFile()  # noqa: SIM115
            self._hash = hashlib.sha256()
            self._size = 0
        elif len(self.fields) >= MAX_FIELDS:
            raise BadInput(f"more than {MAX_FIELDS} form fields")

    def on_part_data(self, data: bytes, start: int, end: int) -> None:
        chunk = data[start:end]
        if self._is_file:
            self._spool.write(chunk)
            self._hash.update(chunk)
            self._size += len(chunk)
        else:
            self._buf += chunk
            if len(self._buf) > MAX_FIELD_BYTES:
                raise BadInput(f"form field {self._name!r} is longer than {MAX_FIELD_BYTES} bytes")

    def on_part_end(self) -> None:
        if self._is_file:
            self._spool.seek(0)
            self.file = UploadedFile(self._spool, self._filename, self._size, self._hash.hexdigest())
            self._spool = None
        elif self._name is not None:
            try:
                self.fields[self._name] = self._buf.decode("utf-8")
            except UnicodeDecodeError:
                raise BadInput(f"form field {self._name!r} is not UTF-8 text") from None

    def discard(self) -> None:
        if self._spool is not None:
            self._spool.close()
            self._spool = None
        if self.file is not None:
            self.file.file.close()
            self.file = None


async def read_multipart_upload(request: Request) -> UploadForm:
    """Parse a ``multipart/form-data`` body as it streams in.

    Raises UnsupportedMedia (415) for another content type, BadInput (422) for a malformed body
    or an interrupted upload; the body cap's 413 (`server.body_limit.BodyTooLarge`) passes through,
    and every spooled byte is discarded on any failure.
    """
    ctype, options = parse_options_header(request.headers.get("content-type", ""))
    if ctype != b"multipart/form-data" or not options.get(b"boundary"):
        raise UnsupportedMedia("expected a multipart/form-data body with a 'file' part")
    collector = _Collector()
    callbacks = {
        name: getattr(collector, name)
        for name in (
            "on_part_begin",
            "on_part_data",
            "on_part_end",
            "on_header_field",
            "on_header_value",
            "on_header_end",
            "on_headers_finished",
        )
    }
    parser = MultipartParser(options[b"boundary"], callbacks)  # type: ignore[arg-type]
    try:
        async for chunk in request.stream():
            if chunk:
                parser.write(chunk)
        parser.finalize()
    except ClientDisconnect:
        collector.discard()
        raise BadInput("upload interrupted: the client disconnected before the body was complete") from None
    except MultipartParseError as exc:
        collector.discard()
        raise BadInput(f"malformed multipart body: {exc}") from None
    except BaseException:
        collector.discard()
        raise
    if collector.file is None:
        collector.discard()
        raise BadInput("the multipart body has no complete 'file' part")
    return UploadForm(file=collector.file, fields=collector.fields)


def multipart_form_schema(file_description: str, fields: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """OpenAPI `openapi_extra` of a route that reads its body with `read_multipart_upload`:
    a required binary ``file`` part plus the given form ``fields`` (name -> JSON schema)."""
    return {
        "requestBody": {
            "required": True,
            "content": {
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "required": ["file"],
                        "properties": {
                            "file": {"type": "string", "format": "binary", "description": file_description},
                            **fields,
                        },
                    }
                }
            },
        }
    }
