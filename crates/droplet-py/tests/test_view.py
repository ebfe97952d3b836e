"""droplet.view(): the live viewer served from the module, with the page built into it."""

import urllib.error
import urllib.request

import pytest

import droplet


def get(url):
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.read().decode("utf-8", "replace")
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode("utf-8", "replace")


def test_view_serves_the_page_from_any_directory_and_stops(tmp_path, monkeypatch):
    # From an empty directory: the page comes from the module, not from a checkout.
    monkeypatch.chdir(tmp_path)
    viewer = droplet.view(port=0, threads=1, open=False)
    try:
        assert viewer.running
        assert viewer.url.startswith("http://127.0.0.1:") and viewer.url.endswith("/")
        status, body = get(viewer.url)
        assert status == 200, body[:300]
        assert "<script" in body
        # The page's own script is served too.
        script = body.split('src="', 1)[1].split('"', 1)[0]
        status, js = get(viewer.url + script.removeprefix("./").lstrip("/"))
        assert status == 200 and len(js) > 1000
    finally:
        viewer.stop()
    assert not viewer.running
    with pytest.raises(OSError):
        urllib.request.urlopen(viewer.url, timeout=2)
    viewer.stop()  # a second stop is a no-op


def test_view_refuses_bad_input(tmp_path):
    with pytest.raises(RuntimeError, match="no_such_scene.toml"):
        droplet.view(tmp_path / "no_such_scene.toml", open=False)
    with pytest.raises(ValueError, match="speed"):
        droplet.view(speed=-1.0, open=False)
