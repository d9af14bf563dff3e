"""The built web UI is served by the server, and references no remote assets (labs are offline)."""

import re
from pathlib import Path

WEB = Path(__file__).resolve().parents[2] / "web"


def test_index_served_with_local_assets(client) -> None:
    r = client.get("/")
    assert r.status_code == 200
    assert "<title>RoadLab</title>" in r.text
    for asset in re.findall(r'(?:src|href)="([^"#]+)"', r.text):
        assert not asset.startswith(("http:", "https:", "//")), asset
        if asset != "docs":
            assert client.get("/" + asset).status_code == 200, asset


def test_no_remote_urls_in_web_sources() -> None:
    for path in WEB.rglob("*"):
        if path.suffix in {".html", ".js", ".css"}:
            assert not re.search(r"https?://", path.read_text()), path
