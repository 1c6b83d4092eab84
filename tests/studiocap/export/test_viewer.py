"""Tests of studiocap.export.viewer: the offline page, in a real headless Chromium."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from studiocap.export.viewer import three_dir, write_viewer


@pytest.fixture(scope="module")
def page(perf, tmp_path_factory):
    try:
        three_dir()
    except OSError as exc:
        pytest.skip(f"three.js is not installed: {exc}")
    return write_viewer(perf, tmp_path_factory.mktemp("view") / "view", title="test <page>")


def test_files_next_to_the_page(page):
    d = page.parent
    for rel in ("performance.glb", "performance.glb.js", "three/three.min.js", "three/GLTFLoader.js",
                "three/OrbitControls.js", "three/LICENSE"):
        assert (d / rel).is_file(), rel
    html = page.read_text()
    assert "test page" in html and "<page>" not in html
    assert "http://" not in html and "https://" not in html  # nothing from the network


def test_missing_three_is_an_oserror_with_the_fix(monkeypatch, tmp_path, perf):
    monkeypatch.setenv("STUDIOCAP_NODE_MODULES", str(tmp_path))
    with pytest.raises(OSError, match="three.js 0.147.0 not found.*setup.sh"):
        write_viewer(perf, tmp_path / "v")


def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    pytest.skip("no Chromium found (bash scripts/setup.sh installs the Debian package chromium)")


def _run(args: list[str], url: str, tmp_path) -> subprocess.CompletedProcess:
    # SwiftShader: software WebGL, no GPU needed; a private profile; no sandbox as root.
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu-sandbox", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader", "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
           "--window-size=320,240", "--enable-logging=stderr", "--v=0", *args, url]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


@pytest.mark.slow
def test_page_plays_in_headless_chromium(page, tmp_path):
    import cv2

    url = page.resolve().as_uri()
    res = _run(["--virtual-time-budget=1500", "--dump-dom"], url, tmp_path)
    assert 'data-status="ready"' in res.stdout, (res.stdout[-2000:], res.stderr[-2000:])
    console = [ln for ln in res.stderr.splitlines() if ":CONSOLE" in ln]  # any console message at all
    assert console == []
    shots = []
    for k, budget in enumerate((1000, 1100)):  # 2.5 frames apart at 25 fps
        png = tmp_path / f"shot{k}.png"
        _run([f"--virtual-time-budget={budget}", f"--screenshot={png}"], url, tmp_path)
        img = cv2.imread(str(png))
        assert img is not None and img.shape[:2] == (240, 320)
        shots.append(img.astype(np.int16))
    for img in shots:  # not blank: the page's background colour #1d2127 and much else
        bg = np.all(np.abs(img - np.array([0x27, 0x21, 0x1D])) < 6, axis=2)
        assert 0.3 < bg.mean() < 0.98
        body = np.all(img > 150, axis=2)  # the light grey body under the lights
        assert body.sum() > 100
    assert np.abs(shots[0] - shots[1]).max() > 50  # the body moved
    assert (np.abs(shots[0] - shots[1]).max(axis=2) > 30).sum() > 50


@pytest.mark.slow
def test_a_broken_page_reports_the_error(page, tmp_path):
    # The checks above can fail: the same page with a corrupt .glb says so.
    import shutil as sh

    bad = tmp_path / "bad"
    sh.copytree(page.parent, bad)
    (bad / "performance.glb.js").write_text('window.STUDIOCAP_GLB = "bm90IGEgZ2xiIGF0IGFsbA==";\n')
    res = _run(["--virtual-time-budget=1500", "--dump-dom"], (bad / "index.html").resolve().as_uri(), tmp_path)
    assert 'data-status="error"' in res.stdout, res.stdout[-1500:]
