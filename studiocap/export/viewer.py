"""An offline HTML viewer of a performance: the animated ``.glb`` played by three.js with orbit controls.

:func:`write_viewer` writes a folder that works from ``file://`` without a network or a
web server::

    view/
      index.html            the page (plays in a loop; drag to orbit, wheel to zoom)
      performance.glb       the glTF export (:mod:`.gltf`)
      performance.glb.js    the same bytes, base64, as a classic script
      three/three.min.js, three/GLTFLoader.js, three/OrbitControls.js

Browsers refuse ``fetch`` and ES-module imports from ``file://`` pages, so the page
loads everything as classic scripts: the ``.glb`` as base64 in a script, and three.js
r147 (``three@0.147.0`` from the npm registry), the last release that ships the
classic-script builds ``build/three.min.js`` and ``examples/js/`` (r148 dropped them).
The three.js files are copied from the npm install that ``scripts/setup.sh`` makes
(``.venv/node/node_modules/three``; another folder through ``STUDIOCAP_NODE_MODULES``).

The page reports its state for automated checks: ``<body data-status>`` is ``loading``,
``ready`` (the model is in the scene and playing) or ``error`` (an uncaught error or a
``console.error``, with the messages in ``data-errors``). ``index.html#t=SECONDS`` holds the animation at that time.
"""

from __future__ import annotations

import base64
import os
import shutil
import sys
from pathlib import Path

from toolkit.fileio import atomic_write

from .gltf import glb_bytes
from .performance import Performance

__all__ = ["THREE_VERSION", "node_modules_dir", "three_dir", "write_viewer"]

THREE_VERSION = "0.147.0"
_THREE_FILES = {
    "three.min.js": "build/three.min.js",
    "GLTFLoader.js": "examples/js/loaders/GLTFLoader.js",
    "OrbitControls.js": "examples/js/controls/OrbitControls.js",
}


def node_modules_dir() -> Path:
    """The ``node_modules`` folder of the npm packages: ``$STUDIOCAP_NODE_MODULES`` or ``<venv>/node/node_modules``."""
    env = os.environ.get("STUDIOCAP_NODE_MODULES")
    return Path(env) if env else Path(sys.prefix) / "node" / "node_modules"


def three_dir() -> Path:
    """The npm package ``three`` (see :func:`node_modules_dir`).

    Raises
    ------
    OSError
        If it or one of its classic-script files is missing, with the command that installs it.
    """
    d = node_modules_dir() / "three"
    missing = [rel for rel in _THREE_FILES.values() if not (d / rel).is_file()]
    if missing:
        raise OSError(
            f"{d}: three.js {THREE_VERSION} not found (missing {missing[0]}); run bash scripts/setup.sh "
            f"or npm install --prefix {d.parent.parent} three@{THREE_VERSION}"
        )
    return d


_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>__TITLE__</title>
<style>
html, body { margin: 0; height: 100%; overflow: hidden; background: #1d2127; font: 13px sans-serif; color: #ccd; }
canvas { display: block; }
#info { position: absolute; left: 10px; top: 8px; pointer-events: none; }
</style>
</head>
<body data-status="loading">
<div id="info">__TITLE__ &middot; <span id="time"></span> &middot; drag to orbit, wheel to zoom</div>
<script>
window.studiocapErrors = [];
function studiocapFail(msg) {
  window.studiocapErrors.push(String(msg));
  document.body.dataset.status = "error";
  document.body.dataset.errors = window.studiocapErrors.join(" | ");
}
window.addEventListener("error", function (e) { studiocapFail(e.message || e); });
(function () {
  var original = console.error;
  console.error = function () { studiocapFail(Array.prototype.join.call(arguments, " ")); original.apply(console, arguments); };
})();
window.addEventListener("unhandledrejection", function (e) { studiocapFail(e.reason); });
</script>
<script src="three/three.min.js"></script>
<script src="three/GLTFLoader.js"></script>
<script src="three/OrbitControls.js"></script>
<script src="performance.glb.js"></script>
<script>
(function () {
  var hold = /[#&]t=([0-9.]+)/.exec(location.hash);
  var renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(window.innerWidth, window.innerHeight);
  renderer.outputEncoding = THREE.sRGBEncoding;
  document.body.appendChild(renderer.domElement);
  var scene = new THREE.Scene();
  scene.background = new THREE.Color(0x1d2127);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x404050, 0.9));
  var sun = new THREE.DirectionalLight(0xffffff, 0.8);
  sun.position.set(2, 4, 3);
  scene.add(sun);
  scene.add(new THREE.GridHelper(6, 12, 0x667788, 0x3a4048));
  var camera = new THREE.PerspectiveCamera(40, window.innerWidth / window.innerHeight, 0.05, 100);
  camera.position.set(0, 1.4, 4.5);
  var controls = new THREE.OrbitControls(camera, renderer.domElement);
  controls.target.set(0, 1, 0);
  controls.update();
  var mixer = null, duration = 0, clock = new THREE.Clock();
  var bin = atob(window.STUDIOCAP_GLB);
  var bytes = new Uint8Array(bin.length);
  for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  new THREE.GLTFLoader().parse(bytes.buffer, "", function (gltf) {
    scene.add(gltf.scene);
    gltf.scene.traverse(function (o) { if (o.isMesh) o.frustumCulled = false; });
    mixer = new THREE.AnimationMixer(gltf.scene);
    gltf.animations.forEach(function (clip) { duration = Math.max(duration, clip.duration); mixer.clipAction(clip).play(); });
    var box = new THREE.Box3().setFromObject(gltf.scene);
    var c = box.getCenter(new THREE.Vector3());
    var size = box.getSize(new THREE.Vector3()).length();
    controls.target.copy(c);
    camera.position.set(c.x, c.y + 0.2 * size, c.z + 1.6 * size);
    controls.update();
    if (hold) mixer.setTime(parseFloat(hold[1]));
    document.body.dataset.status = "ready";
  }, function (err) { studiocapFail(err && err.message ? err.message : err); });
  function tick() {
    requestAnimationFrame(tick);
    var dt = clock.getDelta();
    if (mixer && !hold) mixer.update(dt);
    if (mixer) document.getElementById("time").textContent = (mixer.time % Math.max(duration, 1e-6)).toFixed(2) + " s";
    controls.update();
    renderer.render(scene, camera);
  }
  window.addEventListener("resize", function () {
    camera.aspect = window.innerWidth / window.innerHeight;
    camera.updateProjectionMatrix();
    renderer.setSize(window.innerWidth, window.innerHeight);
  });
  tick();
})();
</script>
</body>
</html>
"""


def write_viewer(perf: Performance, folder: str | os.PathLike, *, title: str = "studiocap performance") -> Path:
    """Write the offline viewer of a performance (module docstring).

    Parameters
    ----------
    perf : Performance
    folder : path
        Created if missing; its ``index.html``, ``performance.glb``, ``performance.glb.js``
        and ``three/`` are replaced.
    title : str
        Page title.

    Returns
    -------
    Path
        ``folder / 'index.html'``.

    Raises
    ------
    OSError
        If three.js is not installed (:func:`three_dir`).
    """
    src = three_dir()
    out = Path(folder)
    (out / "three").mkdir(parents=True, exist_ok=True)
    for name, rel in _THREE_FILES.items():
        shutil.copyfile(src / rel, out / "three" / name)
    shutil.copyfile(src / "LICENSE", out / "three" / "LICENSE")
    data = glb_bytes(perf)
    atomic_write(out / "performance.glb", data)
    atomic_write(out / "performance.glb.js", "window.STUDIOCAP_GLB = \"" + base64.b64encode(data).decode("ascii") + "\";\n")
    safe = "".join(ch for ch in title if ch not in "<>&\"'")
    page = out / "index.html"
    atomic_write(page, _PAGE.replace("__TITLE__", safe))  # last: a page only where its files are whole
    return page
