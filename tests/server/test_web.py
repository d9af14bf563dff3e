"""The built web UI is served by the server, and references no remote assets (labs are offline)."""

import re
from pathlib import Path

import pytest

WEB = Path(__file__).resolve().parents[2] / "web"


def _local_assets(client, page: str) -> list[str]:
    r = client.get(page)
    assert r.status_code == 200, page
    assets = re.findall(r'(?:src|href|url)\s*[=:]\s*["\']([^"\'#]+)["\']', r.text)
    for asset in assets:
        assert not asset.startswith(("http:", "https:", "//")), (page, asset)
    return assets


def test_index_served_with_local_assets(client) -> None:
    r = client.get("/")
    assert "<title>RoadLab</title>" in r.text
    for asset in _local_assets(client, "/"):
        if asset not in ("docs", "redoc") and not asset.startswith("data:"):
            assert client.get("/" + asset).status_code == 200, asset


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_api_docs_use_vendored_assets(client, page: str) -> None:
    """Swagger UI and ReDoc load their scripts from web/vendor, not from a CDN (blank page offline)."""
    assets = _local_assets(client, page)
    scripts = [a for a in assets if a.endswith(".js")]
    assert scripts and all(a.startswith("vendor/") for a in scripts), assets
    for asset in assets:
        if asset != "openapi.json":
            r = client.get("/" + asset)
            assert r.status_code == 200 and len(r.content) > 500, asset
    assert "fonts.googleapis" not in client.get(page).text


def test_no_remote_urls_in_web_sources() -> None:
    """Our own sources (third-party bundles under web/vendor carry URLs in comments and strings)."""
    for path in WEB.rglob("*"):
        if "vendor" in path.relative_to(WEB).parts:
            continue
        if path.suffix in {".html", ".js", ".css"}:
            assert not re.search(r"https?://", path.read_text()), path


def test_vendored_libraries_keep_their_licences() -> None:
    for lib in ("uplot", "swagger-ui", "redoc"):
        assert (WEB / "vendor" / lib / "LICENSE").is_file(), lib
