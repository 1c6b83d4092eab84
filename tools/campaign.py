"""The hardening campaign of issue 19: bad inputs, faults and exploits against the command line.

Every case runs one ``studiocap`` command (a subprocess, as a user would) on a tiny
simulated session and classifies what happened:

- ``pass``: what the case expects (a refusal: exit 2 and one line naming the file or
  argument; a warning; a clean result; a clean interruption);
- ``traceback``: a Python traceback on stderr;
- ``hang``: the command did not end within the case's timeout (killed);
- ``silent``: exit 0 where a refusal or a warning was due, or a result that its check
  finds wrong (stale files, wrong frames);
- ``unnamed``: a refusal that does not name the file or argument, or is not one line;
- ``outside``: a file outside the command's output was written, changed or deleted (a
  canary folder, the inputs and the session are fingerprinted before and after);
- ``other``: any other exit status or outcome.

Usage::

    nice -n 19 .venv/bin/python tools/campaign.py [--work /tmp/h19/campaign] [--only SUBSTRING]
        [--class NAME] [--fast] [--list] [--timeout-factor F]

It prints one line per case and a table of counts per class of input. ``--fast`` runs
the quick cases only (the ones :mod:`tests/test_campaign.py` runs too). Exit status 1 if
any case did not pass.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere: the project's own readers and writers
    sys.path.insert(0, str(REPO))

from toolkit.fileio import read_toml, write_toml  # noqa: E402 - after the path
PY = sys.executable
CHECK_LAYOUT = REPO.parent / "shared" / "tools" / "check_layout.py"

# -- the cases -------------------------------------------------------------------------


@dataclass
class Case:
    """One run of the command line and what it must give."""

    cls: str
    name: str
    argv: list[str]
    expect: str  # error | ok | warn | interrupt | okerr (either exit 0 or a named error)
    needle: str = ""  # what the message must contain (the file or argument), case-insensitive
    outputs: list[str] = field(default_factory=list)  # paths the command may write (relative to the case folder)
    post: Callable[[Path, subprocess.CompletedProcess], str | None] | None = None
    timeout: float = 60.0
    signal_after: float | None = None  # send SIGINT (or signum) after this many seconds
    signum: int = signal.SIGINT
    signal_when: str | None = None  # send the signal when this path (relative to the case folder) appears
    fast: bool = False
    cwd_env: dict[str, str] = field(default_factory=dict)
    concurrent: list[str] | None = None  # a second command started at the same time (the lock)


CASES: list[Callable[[Path, "Base"], Case | list[Case]]] = []
#: builder name -> the classes of its cases (``--class`` builds only the builders it needs)
CLASSES: dict[str, tuple[str, ...]] = {}


def case(*classes: str) -> Callable:
    """Register a builder of cases of these classes."""
    def register(fn: Callable[[Path, "Base"], Case | list[Case]]) -> Callable:
        CASES.append(fn)
        CLASSES[fn.__name__] = classes
        return fn
    return register


class Base:
    """The tiny session every case starts from (simulated once, then copied)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.session = root / "session"
        self.take = self.session / "take"
        self.calib = self.session / "calibration"
        self.truth = self.session / "truth"
        self.recon = root / "recon"
        self.footage = root / "footage"

    def build(self, *, recon: bool) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        if not (self.take / "take.toml").is_file():
            run_cli(["simulate", "--actor", "template", "--out", str(self.session), "--frames", "3", "--size", "64x64", "--cameras", "4",
                     "--init-frames", "2", "--resolution", "8", "--calibration-frames", "4", "--board", "charuco",
                     "--hidden-cameras", "1", "--quiet", "--overwrite"], check=True)
        if not self.footage.is_dir():  # footage folder for ingest: <cam>/ images and background/<cam>.png
            tmp = self.root / ".footage"
            shutil.rmtree(tmp, ignore_errors=True)
            shutil.copytree(self.take / "images", tmp)
            shutil.copytree(self.take / "background", tmp / "background")
            tmp.rename(self.footage)
        if recon and not (self.recon / "report.json").is_file():
            run_cli(["reconstruct", str(self.take), "--out", str(self.recon), *RECON_FAST], check=True, timeout=900)
        self.has_recon = (self.recon / "report.json").is_file()


RECON_FAST = ["--no-refine", "--resolution", "8", "--fit-px", "64", "--key-frames", "2", "--stc-iterations", "1",
              "--skeleton-iterations", "1", "--no-keypoints", "--quiet"]


def run_cli(argv: list[str], *, check: bool = False, timeout: float = 600, cwd: Path | None = None) -> subprocess.CompletedProcess:
    p = subprocess.run([PY, "-m", "studiocap", *argv], capture_output=True, text=True, timeout=timeout,
                       cwd=cwd or REPO, env=_env())
    if check and p.returncode != 0:
        raise SystemExit(f"set-up failed: studiocap {' '.join(argv)}\n{p.stderr}")
    return p


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


# helpers that build inputs ---------------------------------------------------------------
def copy_take(base: Base, dst: Path) -> Path:
    shutil.copytree(base.take, dst, symlinks=True)
    return dst


def load_toml(p: Path) -> dict[str, Any]:
    return read_toml(p, missing="no such file")


def dump_toml(p: Path, doc: dict[str, Any]) -> Path:
    p.parent.mkdir(parents=True, exist_ok=True)
    return write_toml(p, doc)


def mutated_rig(base: Base, dst: Path, fn: Callable[[dict], Any]) -> Path:
    doc = load_toml(base.take / "rig.toml")
    fn(doc)
    return dump_toml(dst, doc)


def mutated_take(base: Base, d: Path, fn: Callable[[dict], Any], *, rig: Callable[[dict], Any] | None = None) -> Path:
    t = copy_take(base, d / "take")
    doc = load_toml(t / "take.toml")
    fn(doc)
    dump_toml(t / "take.toml", doc)
    if rig is not None:
        mutated_rig(base, t / "rig.toml", rig)
    return t


def rename_camera(doc: dict, old: str, new: str) -> None:
    for k, v in doc.items():
        if k.startswith("cam_") and v.get("name") == old:
            v["name"] = new


def ingest_argv(src: Path, rig: Path, out: Path, *extra: str) -> list[str]:
    return ["ingest", str(src), "--rig", str(rig), "--out", str(out), "--quiet", *extra]


def record_argv(out: Path, *extra: str, source: str = "sim:3", seconds: str = "0.5") -> list[str]:
    return ["record", source, "--out", str(out), "--seconds", seconds, "--size", "64x48", "--fps", "25",
            "--quiet", *extra]


def recon_argv(take: Path, out: Path, *extra: str) -> list[str]:
    return ["reconstruct", str(take), "--out", str(out), *RECON_FAST, *extra]


def canary_root(d: Path) -> Path:
    return d.parent / "canary"


# -- security: writes and deletes outside the output ------------------------------------
@case("security")
def sec_camera_names(d: Path, base: Base) -> list[Case]:
    out = []
    canary = canary_root(d)
    bad_names = {"dotdot": "../../../canary/evil", "absolute": str(canary / "evil"), "comma": "c1,999",
                 "slash": "a/b", "dot": ".", "empty": "", "space": "c 1", "nul": "c\u00001", "long": "c" * 65}
    for tag, bad in bad_names.items():
        rig = mutated_rig(base, d / tag / "rig.toml", lambda doc, bad=bad: rename_camera(doc, "c1", bad))
        out.append(Case("security", f"record --rig with camera name {tag}", record_argv(d / tag / "rec", "--rig", str(rig), source="sim:4"),
                        "error", "rig.toml", outputs=[f"{tag}/rec"], fast=tag == "dotdot"))
        out.append(Case("security", f"ingest with rig camera name {tag}", ingest_argv(base.footage, rig, d / tag / "ing"),
                        "error", "rig.toml", outputs=[f"{tag}/ing"]))
        t = mutated_take(base, d / tag, lambda doc: None, rig=lambda doc, bad=bad: rename_camera(doc, "c1", bad))
        out.append(Case("security", f"reconstruct --overlays on a take with camera name {tag}",
                        recon_argv(t, d / tag / "out", "--overlays"), "error", "rig.toml", outputs=[f"{tag}/out"]))
    # a take.toml whose camera list names a path
    t = mutated_take(base, d / "takecams", lambda doc: doc["take"].__setitem__("cameras", ["c0", "../../canary", "c2", "c3"]))
    out.append(Case("security", "reconstruct: take.toml cameras holds a path", recon_argv(t, d / "takecams" / "out"),
                    "error", "take.toml", outputs=["takecams/out"], fast=True))
    return out


@case("security")
def sec_overwrite_links(d: Path, base: Base) -> list[Case]:
    canary = canary_root(d)
    out = []
    for cmd in ("record", "ingest", "simulate", "reconstruct"):
        if cmd == "reconstruct" and not base.has_recon:
            continue
        dst = d / cmd
        if cmd == "simulate":
            run_cli(["simulate", "--actor", "template", "--out", str(dst), "--frames", "1", "--size", "32x32", "--cameras", "2", "--init-frames", "1",
                     "--resolution", "8", "--calibration-frames", "0", "--hidden-cameras", "0", "--quiet"], check=True)
            inside = dst / "take" / "images"
        elif cmd == "reconstruct":
            shutil.copytree(base.recon, dst, symlinks=True)
            inside = dst / "meshes"
        else:
            copy_take(base, dst)
            inside = dst / "images"
        os.symlink(canary, inside / "link_to_outside")
        os.symlink(canary / "file.txt", inside / "file_link.txt")
        if cmd == "record":
            argv = record_argv(dst, "--overwrite")
        elif cmd == "ingest":
            argv = ingest_argv(base.footage, base.take / "rig.toml", dst, "--overwrite")
        elif cmd == "simulate":
            argv = ["simulate", "--actor", "template", "--out", str(dst), "--frames", "1", "--size", "32x32", "--cameras", "2", "--init-frames", "1",
                    "--resolution", "8", "--calibration-frames", "0", "--hidden-cameras", "0", "--quiet", "--overwrite"]
        else:
            argv = recon_argv(base.take, dst, "--frames", "0:1")
        out.append(Case("security", f"{cmd} over an output with links to outside", argv, "okerr", cmd == "reconstruct" and "run.json" or "",
                        outputs=[cmd], timeout=400 if cmd == "reconstruct" else 90, fast=cmd == "record"))
    # the output itself a link to an outside folder
    os.symlink(canary, d / "linked_out")
    out.append(Case("security", "record --overwrite into a link to outside", record_argv(d / "linked_out", "--overwrite"),
                    "error", "linked_out", outputs=[]))
    return out


@case("security")
def sec_take_refs(d: Path, base: Base) -> list[Case]:
    canary = canary_root(d)
    out = []
    for tag, ref in (("absolute", str(base.take / "rig.toml")), ("dotdot", "../../../session/take/rig.toml")):
        t = mutated_take(base, d / tag, lambda doc, ref=ref: doc["take"].__setitem__("rig", ref))
        out.append(Case("security", f"reconstruct: take.toml rig {tag}", recon_argv(t, d / tag / "out"), "error", "take.toml",
                        outputs=[f"{tag}/out"], fast=tag == "dotdot"))
    t = copy_take(base, d / "imglink" / "take")
    img = t / "images" / "c0" / "000000.png"
    shutil.copy(img, canary / "outside.png")
    img.unlink()
    os.symlink(canary / "outside.png", img)
    out.append(Case("security", "reconstruct: an image linked to a file outside the take", recon_argv(t, d / "imglink" / "out"),
                    "error", "000000.png", outputs=["imglink/out"], fast=True))
    return out


# -- tracebacks: malformed files -------------------------------------------------------
RIG_MUTATIONS: dict[str, Callable[[dict], Any]] = {
    "metadata integer": lambda doc: doc.__setitem__("metadata", 3),
    "metadata array": lambda doc: doc.__setitem__("metadata", [1, 2]),
    "error_px array": lambda doc: doc["metadata"].__setitem__("error_px", [1.0, 2.0]),
    "error_px table": lambda doc: doc["metadata"].__setitem__("error_px", {"a": 1}),
    "error_px nan": lambda doc: doc["metadata"].__setitem__("error_px", float("nan")),
    "matrix 2x2": lambda doc: doc["cam_0"].__setitem__("matrix", [[1.0, 0.0], [0.0, 1.0]]),
    "matrix nan": lambda doc: doc["cam_0"].__setitem__("matrix", [[float("nan"), 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 1.0]]),
    "size huge": lambda doc: doc["cam_0"].__setitem__("size", [100000, 100000]),
    "size string": lambda doc: doc["cam_0"].__setitem__("size", "64x64"),
    "size zero": lambda doc: doc["cam_0"].__setitem__("size", [0, 64]),
    "rotation table": lambda doc: doc["cam_0"].__setitem__("rotation", {"x": 1}),
    "translation inf": lambda doc: doc["cam_0"].__setitem__("translation", [float("inf"), 0.0, 0.0]),
    "name integer": lambda doc: doc["cam_0"].__setitem__("name", 7),
    "duplicate names": lambda doc: doc["cam_1"].__setitem__("name", "c0"),
    "no cameras": lambda doc: [doc.pop(k) for k in list(doc) if k.startswith("cam_")],
    "distortions string": lambda doc: doc["cam_0"].__setitem__("distortions", "none"),
    "cam section array": lambda doc: doc.__setitem__("cam_0", [1, 2]),
}


@case("malformed rig.toml")
def tb_rig_files(d: Path, base: Base) -> list[Case]:
    out = []
    for i, (tag, fn) in enumerate(RIG_MUTATIONS.items()):
        rig = mutated_rig(base, d / f"r{i}" / "rig.toml", fn)
        out.append(Case("malformed rig.toml", f"ingest --rig: {tag}", ingest_argv(base.footage, rig, d / f"r{i}" / "ing"),
                        "error", "rig.toml", outputs=[f"r{i}/ing"], fast=i < 3))
        out.append(Case("malformed rig.toml", f"record --rig: {tag}", record_argv(d / f"r{i}" / "rec", "--rig", str(rig), source="sim:4"),
                        "error", "rig.toml", outputs=[f"r{i}/rec"]))
        out.append(Case("malformed rig.toml", f"calibrate --intrinsics: {tag}",
                        ["calibrate", str(base.calib), "--board", str(base.calib / "board.toml"), "--out", str(d / f"r{i}" / "cal.toml"),
                         "--intrinsics", str(rig), "--no-report", "--quiet"], "error", "rig.toml", outputs=[f"r{i}/cal.toml"]))
        t = mutated_take(base, d / f"r{i}", lambda doc: None, rig=fn)
        out.append(Case("malformed rig.toml", f"reconstruct on a take's rig.toml: {tag}", recon_argv(t, d / f"r{i}" / "out"),
                        "error", "rig.toml", outputs=[f"r{i}/out"]))
    # other rig formats through rig convert
    for fmt, name, text in (("anipose", "calibration.toml", b"[cam_0]\nname = 3\nsize = [1, 2, 3]\nmatrix = 'x'\n"),
                            ("caliscope", "camera_array.toml", b"[cameras.0]\nsize = [\"a\", 2]\nmatrix = [[1]]\n"),
                            ("opencv", "cam0.yml", b"%YAML:1.0\n---\nK: !!opencv-matrix\n   rows: 2\n   cols: 2\n   dt: d\n   data: [1., 2.]\n"),
                            ("qualisys", "rig.qca.txt", b"<calibration><cameras><camera serial='1'><fov_video right='a'/></camera></cameras></calibration>"),
                            ("anipose", "calibration.toml", b"\xff\xfe not utf8 [cam_0]\n")):
        p = d / f"fmt_{fmt}" / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(text)
        out.append(Case("malformed rig.toml", f"rig convert from a malformed {fmt} file",
                        ["rig", "convert", str(p), str(p.parent / "out.toml"), "--from", fmt, "--quiet"], "error", name,
                        outputs=[f"fmt_{fmt}/out.toml"]))
    return out


BOARD_MUTATIONS: dict[str, Callable[[dict], Any]] = {
    "empty chart origin": lambda doc: doc.__setitem__("chart_origin_m", []),
    "one-value chart origin": lambda doc: doc.__setitem__("chart_origin_m", [0.5]),
    "integer dictionary": lambda doc: doc.__setitem__("dictionary", 4),
    "nan gap": lambda doc: doc.__setitem__("chart_gap_m", float("nan")),
    "negative square": lambda doc: doc.__setitem__("square_length_m", -1.0),
    "squares string": lambda doc: doc.__setitem__("squares_x", "7"),
    "huge squares": lambda doc: doc.__setitem__("squares_x", 10**9),
    "unknown type": lambda doc: doc.__setitem__("type", "circles"),
}


@case("malformed board.toml")
def tb_board_files(d: Path, base: Base) -> list[Case]:
    out = []
    for i, (tag, fn) in enumerate(BOARD_MUTATIONS.items()):
        doc = load_toml(base.calib / "board.toml")
        fn(doc)
        b = dump_toml(d / f"b{i}" / "board.toml", doc)
        out.append(Case("malformed board.toml", f"calibrate --board: {tag}",
                        ["calibrate", str(base.calib), "--board", str(b), "--out", str(d / f"b{i}" / "rig.toml"), "--no-report", "--quiet"],
                        "error", "board.toml", outputs=[f"b{i}/rig.toml"], fast=i < 2))
    return out


TAKE_MUTATIONS: dict[str, tuple[Callable[[dict], Any], str]] = {
    "frames 1e9": (lambda doc: doc["take"].__setitem__("frames", 10**9), "take.toml"),
    "frames negative": (lambda doc: doc["take"].__setitem__("frames", -1), "take.toml"),
    "frames float": (lambda doc: doc["take"].__setitem__("frames", 2.5), "take.toml"),
    "fps true": (lambda doc: doc["take"].__setitem__("fps", True), "take.toml"),
    "fps string": (lambda doc: doc["take"].__setitem__("fps", "25"), "take.toml"),
    "fps nan": (lambda doc: doc["take"].__setitem__("fps", float("nan")), "take.toml"),
    "init beyond the take": (lambda doc: doc["take"].__setitem__("init_frames", [7, 8]), "take.toml"),
    "init reversed": (lambda doc: doc["take"].__setitem__("init_frames", [2, 1]), "take.toml"),
    "cameras unknown": (lambda doc: doc["take"].__setitem__("cameras", ["c0", "zz"]), "take.toml"),
    "cameras integer": (lambda doc: doc["take"].__setitem__("cameras", 4), "take.toml"),
    "take table array": (lambda doc: doc.__setitem__("take", [1]), "take.toml"),
    "format wrong": (lambda doc: doc["take"].__setitem__("format", "studiocap-take/9"), "take.toml"),
    "rig missing file": (lambda doc: doc["take"].__setitem__("rig", "nope.toml"), "nope.toml"),
    "rig integer": (lambda doc: doc["take"].__setitem__("rig", 5), "take.toml"),
    "sync dropped string": (lambda doc: doc.__setitem__("sync", {"dropped": "many"}), "take.toml"),
}


@case("malformed take.toml")
def tb_take_files(d: Path, base: Base) -> list[Case]:
    out = []
    for i, (tag, (fn, needle)) in enumerate(TAKE_MUTATIONS.items()):
        t = mutated_take(base, d / f"t{i}", fn)
        out.append(Case("malformed take.toml", f"reconstruct: take.toml {tag}", recon_argv(t, d / f"t{i}" / "out"),
                        "error", needle, outputs=[f"t{i}/out"], fast=tag in ("frames 1e9", "fps true", "init reversed")))
    return out


@case("malformed data files", "malformed outputs")
def tb_other_files(d: Path, base: Base) -> list[Case]:
    """sync.csv, images, masks, keypoints, points files, truth and reconstruction outputs."""
    out = []
    # sync.csv garbage
    t = copy_take(base, d / "sync" / "take")
    (t / "sync.csv").write_bytes(b"frame,cam,timestamp_ns\n0,c0,notanumber\n\xff\xfe\n")
    out.append(Case("malformed data files", "reconstruct: garbage sync.csv", recon_argv(t, d / "sync" / "out", "--frames", "0:1"),
                    "okerr", "sync.csv", outputs=["sync/out"], timeout=400))
    # an image that is not an image
    t = copy_take(base, d / "img" / "take")
    (t / "images" / "c1" / "000001.png").write_bytes(b"not a png")
    out.append(Case("malformed data files", "reconstruct: an undecodable image", recon_argv(t, d / "img" / "out"),
                    "error", "000001.png", outputs=["img/out"], fast=True))
    # an image of the wrong size
    import cv2
    import numpy as np

    t = copy_take(base, d / "imgsize" / "take")
    cv2.imwrite(str(t / "images" / "c1" / "000001.png"), np.zeros((10, 10, 3), np.uint8))
    out.append(Case("malformed data files", "reconstruct: an image of the wrong size", recon_argv(t, d / "imgsize" / "out"),
                    "error", "000001.png", outputs=["imgsize/out"]))
    # a background plate missing / wrong
    t = copy_take(base, d / "plate" / "take")
    (t / "background" / "c2.png").write_bytes(b"")
    out.append(Case("malformed data files", "reconstruct: an empty clean plate", recon_argv(t, d / "plate" / "out"),
                    "error", "c2.png", outputs=["plate/out"]))
    # points file for calibrate
    pts = d / "points" / "points.toml"
    pts.parent.mkdir(parents=True)
    pts.write_bytes(b"[points]\nfloor = [[0, 0, 'x']]\n")
    out.append(Case("malformed data files", "calibrate --points: malformed points file",
                    ["calibrate", str(base.calib), "--board", str(base.calib / "board.toml"), "--out", str(d / "points" / "rig.toml"),
                     "--points", str(pts), "--no-report", "--quiet"], "error", "points.toml", outputs=["points/rig.toml"]))
    # keypoint JSON in a take
    t = copy_take(base, d / "kp" / "take")
    (t / "keypoints" / "c0").mkdir(parents=True)
    (t / "keypoints" / "c0" / "000000.json").write_text('{"people": [{"pose_keypoints_2d": [1, "a", NaN]}]}')
    (t / "keypoints" / "names.json").write_text('{"format": 3, "names": 5}')
    out.append(Case("malformed data files", "reconstruct: malformed keypoint JSON in the take",
                    recon_argv(t, d / "kp" / "out", "--frames", "0:1"), "okerr", "json", outputs=["kp/out"], timeout=400))
    if not base.has_recon:
        return out
    # reconstruction outputs read by evaluate / render / export / view
    for tag, fname, data in (("body", "body.json", b'{"format": "studiocap-body/1", "resolution": "x"}'),
                             ("body nan", "body.json", b'{"format": "studiocap-body/1", "resolution": NaN}'),
                             ("poses", "poses.json", b'{"format": "studiocap-poses/1", "params": 3, "frames": [[1, 2]]}'),
                             ("poses not json", "poses.json", b"\xff\x00{"),
                             ("mesh", "meshes/000000.ply", b"ply\nformat ascii 1.0\nelement vertex 100000000000\nend_header\n"),
                             ("report", "report.json", b"[1, 2")):
        o = d / f"out_{tag.replace(' ', '_')}"
        shutil.copytree(base.recon, o, symlinks=True)
        (o / fname).write_bytes(data)
        needle = Path(fname).name
        # evaluate compares meshes and poses: it needs no body.json (a broken one may be ignored)
        out.append(Case("malformed outputs", f"evaluate: malformed {tag}", ["evaluate", str(o), "--truth", str(base.truth),
                        "--no-silhouettes", "--no-renders"], "okerr" if fname == "body.json" else "error", needle,
                        outputs=[], fast=tag == "body"))
        # export and render read no report.json
        out.append(Case("malformed outputs", f"export glb: malformed {tag}", ["export", str(o), "--format", "glb", "--out", str(o / "x.glb")],
                        "okerr" if fname == "report.json" else "error", needle, outputs=[o.name + "/x.glb"]))
        out.append(Case("malformed outputs", f"render: malformed {tag}", ["render", str(o), "--take", str(base.take), "--out", str(o / "r"),
                        "--no-video", "--frames", "0:1", "--orbit", "1", "--quiet"], "error" if fname.endswith(".ply") else "okerr",
                        needle, outputs=[o.name + "/r"]))  # render reads the meshes (and the take) only
    # truth files for evaluate
    tr = d / "truth"
    shutil.copytree(base.truth, tr, symlinks=True)
    (tr / "poses.json").write_text('{"format": "studiocap-poses/1", "joints": {"a": [[NaN]]}}')
    out.append(Case("malformed outputs", "evaluate: malformed truth/poses.json", ["evaluate", str(base.recon), "--truth", str(tr),
                    "--no-silhouettes", "--no-renders"], "error", "poses.json", outputs=[]))
    return out


@case("non-UTF-8 and empty")
def tb_non_utf8(d: Path, base: Base) -> list[Case]:
    out = []
    t = copy_take(base, d / "take")
    (t / "take.toml").write_bytes((t / "take.toml").read_bytes() + b"\n# \xff\xfe\n")
    out.append(Case("non-UTF-8 and empty", "reconstruct: non-UTF-8 take.toml", recon_argv(t, d / "out"), "error", "take.toml",
                    outputs=["out"], fast=True))
    r = d / "rig.toml"
    r.write_bytes((base.take / "rig.toml").read_bytes().replace(b'"c1"', b'"c\xe91"'))
    out.append(Case("non-UTF-8 and empty", "ingest: non-UTF-8 rig.toml", ingest_argv(base.footage, r, d / "ing"), "error", "rig.toml",
                    outputs=["ing"]))
    b = d / "board.toml"
    b.write_bytes(b"\xff" + (base.calib / "board.toml").read_bytes())
    out.append(Case("non-UTF-8 and empty", "calibrate: non-UTF-8 board.toml",
                    ["calibrate", str(base.calib), "--board", str(b), "--out", str(d / "cal.toml"), "--no-report", "--quiet"],
                    "error", "board.toml", outputs=["cal.toml"]))
    out.append(Case("non-UTF-8 and empty", "reconstruct: empty frame range", recon_argv(base.take, d / "empty", "--frames", "2:1"),
                    "error", "--frames", outputs=["empty"], fast=True))
    out.append(Case("non-UTF-8 and empty", "reconstruct: frame range beyond the take", recon_argv(base.take, d / "beyond", "--frames", "10:20"),
                    "error", "--frames", outputs=["beyond"]))
    # a take whose masks are all background: a hull of 0 voxels / nothing to fit
    import numpy as np

    t = copy_take(base, d / "nomask" / "take")
    import cv2

    for cam in ("c0", "c1", "c2", "c3"):
        (t / "masks" / cam).mkdir(parents=True, exist_ok=True)
        for f in range(3):
            cv2.imwrite(str(t / "masks" / cam / f"{f:06d}.png"), np.zeros((64, 64), np.uint8))
    out.append(Case("non-UTF-8 and empty", "reconstruct: every mask empty (0-voxel hull)", recon_argv(t, d / "nomask" / "out"),
                    "error", "mask", outputs=["nomask/out"], timeout=300))
    return out


@case("sizes")
def tb_sizes(d: Path, base: Base) -> list[Case]:
    cases = [
        Case("sizes", "record --size 100000x100000", record_argv(d / "r1", "--size", "100000x100000"), "error", "--size", outputs=["r1"], fast=True),
        Case("sizes", "simulate --size 100000x100000", ["simulate", "--out", str(d / "s1"), "--size", "100000x100000", "--quiet"],
             "error", "size", outputs=["s1"]),
        Case("sizes", "simulate --resolution 100000", ["simulate", "--out", str(d / "s2"), "--resolution", "100000", "--quiet"],
             "error", "resolution", outputs=["s2"]),
        Case("sizes", "reconstruct --resolution 100000", recon_argv(base.take, d / "o1", "--resolution", "100000"), "error",
             "resolution", outputs=["o1"]),
        Case("sizes", "simulate --frames 1000000000", ["simulate", "--out", str(d / "s3"), "--frames", "1000000000", "--quiet"],
             "error", "frames", outputs=["s3"]),
        Case("sizes", "simulate --fov 180", ["simulate", "--out", str(d / "s4"), "--fov", "180", "--quiet"], "error", "fov", outputs=["s4"]),
        Case("sizes", "simulate --cameras 100000", ["simulate", "--out", str(d / "s5"), "--cameras", "100000", "--quiet"],
             "error", "cameras", outputs=["s5"]),
        Case("sizes", "render --orbit-size 100000x100000", ["render", str(base.recon), "--take", str(base.take), "--out", str(d / "rr"),
             "--orbit", "1", "--orbit-size", "100000x100000", "--quiet"], "error", "orbit-size", outputs=["rr"]),
        Case("sizes", "render --supersample 10000", ["render", str(base.recon), "--take", str(base.take), "--out", str(d / "rs"),
             "--orbit", "1", "--supersample", "10000", "--quiet"], "error", "supersample", outputs=["rs"]),
        Case("sizes", "record --fps 1e-6", record_argv(d / "r2", "--fps", "1e-6"), "error", "--fps", outputs=["r2"], timeout=20, fast=True),
        Case("sizes", "record --seconds 1e12 --fps 1000 (bounded)", record_argv(d / "r3", "--fps", "1000", seconds="1e12"),
             "error", "--seconds", outputs=["r3"], timeout=20),
    ]
    return [c for c in cases if base.has_recon or str(base.recon) not in c.argv]


@case("pipes and devices")
def tb_devices(d: Path, base: Base) -> list[Case]:
    out = []
    fifo = d / "pipe.toml"
    os.mkfifo(fifo)
    out.append(Case("pipes and devices", "ingest --rig /dev/zero", ingest_argv(base.footage, Path("/dev/zero"), d / "i1"), "error",
                    "/dev/zero", outputs=["i1"], timeout=20, fast=True))
    out.append(Case("pipes and devices", "ingest --rig a named pipe", ingest_argv(base.footage, fifo, d / "i2"), "error", "pipe.toml",
                    outputs=["i2"], timeout=20, fast=True))
    out.append(Case("pipes and devices", "record --rig a named pipe", record_argv(d / "r1", "--rig", str(fifo)), "error", "pipe.toml",
                    outputs=["r1"], timeout=20))
    out.append(Case("pipes and devices", "calibrate --board a named pipe", ["calibrate", str(base.calib), "--board", str(fifo), "--out",
                    str(d / "c.toml"), "--no-report", "--quiet"], "error", "pipe.toml", outputs=["c.toml"], timeout=20))
    t = copy_take(base, d / "t1" / "take")
    (t / "take.toml").unlink()
    os.symlink("/dev/zero", t / "take.toml")
    out.append(Case("pipes and devices", "reconstruct: take.toml linked to /dev/zero", recon_argv(t, d / "t1" / "out"), "error",
                    "take.toml", outputs=["t1/out"], timeout=30))
    t = copy_take(base, d / "t2" / "take")
    (t / "take.toml").unlink()
    os.mkfifo(t / "take.toml")
    out.append(Case("pipes and devices", "reconstruct: take.toml a named pipe", recon_argv(t, d / "t2" / "out"), "error",
                    "take.toml", outputs=["t2/out"], timeout=30))
    cal = d / "cal"
    shutil.copytree(base.calib, cal)
    (cal / "c1" / "000001.png").unlink()
    os.mkfifo(cal / "c1" / "000001.png")
    out.append(Case("pipes and devices", "calibrate: an image that is a named pipe", ["calibrate", str(cal), "--board", str(cal / "board.toml"),
                    "--out", str(d / "cal.toml"), "--no-report", "--quiet"], "error", "000001.png", outputs=["cal.toml"], timeout=60))
    t = copy_take(base, d / "t3" / "take")
    (t / "images" / "c2" / "000000.png").unlink()
    os.mkfifo(t / "images" / "c2" / "000000.png")
    out.append(Case("pipes and devices", "reconstruct: an image that is a named pipe", recon_argv(t, d / "t3" / "out"), "error",
                    "000000.png", outputs=["t3/out"], timeout=60))
    src = d / "foot"
    shutil.copytree(base.footage, src)
    (src / "c3" / "000002.png").unlink()
    os.mkfifo(src / "c3" / "000002.png")
    out.append(Case("pipes and devices", "ingest: a frame that is a named pipe", ingest_argv(src, base.take / "rig.toml", d / "i3"),
                    "warn", "000002.png", outputs=["i3"], timeout=60))
    return out


# -- silent results ----------------------------------------------------------------------
def _take_frames(p: Path) -> int:
    return int(load_toml(p / "take.toml")["take"]["frames"])


@case("silent")
def silent_frames(d: Path, base: Base) -> list[Case]:
    out = []
    src = d / "gap"
    shutil.copytree(base.footage, src)
    (src / "c2" / "000001.png").unlink()

    def gap_post(cd: Path, p) -> str | None:
        t = cd / "gap_take"
        if not (t / "take.toml").is_file():
            return "no take written"
        got = sorted(x.name for x in (t / "images" / "c2").iterdir())
        if "000001.png" in got or "000002.png" not in got:
            return f"camera c2 frames shifted: {got}"
        return None

    out.append(Case("silent", "ingest: a frame missing in one camera", ingest_argv(src, base.take / "rig.toml", d / "gap_take"), "warn",
                    "c2", outputs=["gap_take"], post=gap_post, fast=True))
    src = d / "unpadded"
    shutil.copytree(base.footage, src)
    for cam in ("c1",):
        for f in range(3):
            (src / cam / f"{f:06d}.png").rename(src / cam / f"{f}.png")
    # 10.png should not slot between 1 and 2
    shutil.copy(src / "c1" / "2.png", src / "c1" / "10.png")

    def unpadded_post(cd: Path, p, src: Path = src) -> str | None:
        t = cd / "unp_take"
        if not (t / "take.toml").is_file():
            return None if p.returncode == 2 else "no take"
        import cv2
        import numpy as np

        img_src = cv2.imread(str(src / "c1" / "2.png"))
        img_take = cv2.imread(str(t / "images" / "c1" / "000002.png"))
        return None if img_take is not None and np.array_equal(img_src, img_take) else "frame 2 of c1 is not 2.png"

    out.append(Case("silent", "ingest: unpadded frame names (1, 10, 2)", ingest_argv(src, base.take / "rig.toml", d / "unp_take"), "warn",
                    "c1", outputs=["unp_take"], post=unpadded_post))
    # files:DIR with c0..c11 and a rig cam0..cam11
    import cv2
    import numpy as np

    src = d / "files12"
    for i in range(12):
        (src / f"c{i}").mkdir(parents=True)
        for f in range(3):
            cv2.imwrite(str(src / f"c{i}" / f"{f:06d}.png"), np.full((48, 64, 3), 10 * i, np.uint8))
    rigdoc = load_toml(base.take / "rig.toml")
    cams = [k for k in rigdoc if k.startswith("cam_")]
    tmpl = rigdoc[cams[0]]
    for k in cams:
        del rigdoc[k]
    for i in range(12):
        rigdoc[f"cam_{i}"] = dict(tmpl, name=f"cam{i}", size=[64, 48])
    rig12 = dump_toml(d / "rig12.toml", rigdoc)

    def files_post(cd: Path, p) -> str | None:
        if p.returncode == 2:
            return None
        t = cd / "files_take"
        got = sorted((t / "images" / "cam2").glob("000000.*"))  # record writes .jpg by default
        img = cv2.imread(str(got[0])) if got else None
        if img is None:
            return "no image for cam2"
        return None if abs(int(img.mean()) - 20) <= 2 else f"cam2 recorded the footage of another folder (mean {img.mean():.0f})"

    out.append(Case("silent", "record files:DIR c0..c11 with a rig cam0..cam11", record_argv(d / "files_take", "--rig", str(rig12),
                    source=f"files:{src}", seconds="0.2"), "okerr", "cam", outputs=["files_take"], post=files_post, timeout=60))
    return out


@case("silent")
def silent_overwrite_fewer(d: Path, base: Base) -> list[Case]:
    out = []

    def stale(folder: str, cams: list[str]) -> Callable:
        def post(cd: Path, p) -> str | None:
            left = [c for c in cams if any((cd / folder).rglob(c))]
            return f"stale files of cameras {left} remain" if left else None
        return post

    r = d / "rec"
    run_cli(record_argv(r, source="sim:4"), check=True)
    out.append(Case("silent", "record --overwrite with fewer cameras", record_argv(r, "--overwrite", source="sim:2"), "ok", "",
                    outputs=["rec"], post=stale("rec", ["cam3", "cam2"]), fast=True))
    i = d / "ing"
    run_cli(ingest_argv(base.footage, base.take / "rig.toml", i), check=True)
    rig2 = mutated_rig(base, d / "rig2.toml", lambda doc: [doc.pop(k) for k in ("cam_2", "cam_3")])
    out.append(Case("silent", "ingest --overwrite with fewer cameras", ingest_argv(base.footage, rig2, i, "--overwrite"), "ok", "",
                    outputs=["ing"], post=stale("ing", ["c3", "c2"])))
    s = d / "sim"
    sim = ["simulate", "--actor", "template", "--out", str(s), "--frames", "1", "--size", "32x32", "--init-frames", "1", "--resolution", "8",
           "--calibration-frames", "1", "--board", "charuco", "--hidden-cameras", "0", "--quiet"]
    run_cli([*sim, "--cameras", "4"], check=True)
    out.append(Case("silent", "simulate --overwrite with fewer cameras", [*sim, "--cameras", "2", "--overwrite"], "ok", "",
                    outputs=["sim"], post=stale("sim", ["c3", "c2"])))
    # simulate --out EXISTING without --overwrite: nothing rewritten
    out.append(Case("silent", "simulate --out EXISTING without --overwrite", [*sim, "--cameras", "2", "--seed", "3"], "error", "sim",
                    outputs=[], fast=True))
    return out


@case("content")
def silent_content(d: Path, base: Base) -> list[Case]:
    import cv2
    import numpy as np

    out = []
    for tag, value in (("black", 0), ("saturated", 255)):
        src = d / tag
        shutil.copytree(base.footage, src)
        for f in range(3):
            cv2.imwrite(str(src / "c1" / f"{f:06d}.png"), np.full((64, 64, 3), value, np.uint8))
        out.append(Case("content", f"ingest: camera c1 all {tag}", ingest_argv(src, base.take / "rig.toml", d / f"{tag}_take"), "warn",
                        "c1", outputs=[f"{tag}_take"], fast=tag == "black"))
    for tag, value in (("foreground", 255), ("background", 0)):
        t = copy_take(base, d / f"mask_{tag}" / "take")
        (t / "masks" / "c2").mkdir(parents=True, exist_ok=True)
        for cam in ("c0", "c1", "c3"):  # the others from the truth
            shutil.copytree(base.truth / "masks" / cam, t / "masks" / cam)
        for f in range(3):
            cv2.imwrite(str(t / "masks" / "c2" / f"{f:06d}.png"), np.full((64, 64), value, np.uint8))
        out.append(Case("content", f"reconstruct: masks of c2 all {tag}", recon_argv(t, d / f"mask_{tag}" / "out"), "warn", "c2",
                        outputs=[f"mask_{tag}/out"], timeout=400))
    # a camera whose silhouettes disagree with the others: c3's masks shifted
    t = copy_take(base, d / "disagree" / "take")
    for cam in ("c0", "c1", "c2", "c3"):
        shutil.copytree(base.truth / "masks" / cam, t / "masks" / cam)
    for f in range(3):
        p = t / "masks" / "c3" / f"{f:06d}.png"
        m = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(p), np.roll(m, 24, axis=1))
    out.append(Case("content", "reconstruct: c3's silhouettes disagree with the others", recon_argv(t, d / "disagree" / "out"), "warn",
                    "c3", outputs=["disagree/out"], timeout=400))
    return out


# -- faults: signals and concurrency ------------------------------------------------------
def _layout_ok(take: Path) -> str | None:
    if not (take / "take.toml").is_file():
        return None  # nothing kept (interrupted before the first frame set): the command said so
    p = subprocess.run([PY, str(CHECK_LAYOUT), "take", str(take)], capture_output=True, text=True, timeout=120)
    return None if p.returncode == 0 else "check_layout: " + " | ".join(p.stdout.strip().splitlines()[-3:])


@case("signals")
def faults_signals(d: Path, base: Base) -> list[Case]:
    out = []
    # the first moments: Python starting, then loading studiocap (one line, nothing written)
    for t in (0.05, 0.1, 0.2, 0.3):
        name = f"early{t}"
        out.append(Case("signals", f"record: SIGINT at {t} s (while loading)",
                        record_argv(d / name, seconds="5", source="sim:2"), "interrupt", "frame sets", outputs=[name],
                        signal_after=t, timeout=60, post=lambda cd, p, name=name: _layout_ok(cd / name),
                        fast=t == 0.3))
    # from the process's start: under load the first second or two are Python loading
    # studiocap (a Ctrl-C there must end it cleanly too, with nothing written)
    for i, t in enumerate((0.5, 1.0, 2.0, 3.0, 4.0, 5.5)):
        name = f"rec{i}"
        out.append(Case("signals", f"record: SIGINT at {t} s", record_argv(d / name, "--writers", "2", seconds="5", source="sim:3"),
                        "interrupt", "frame sets", outputs=[name], signal_after=t, timeout=60,
                        post=lambda cd, p, name=name: _layout_ok(cd / name), fast=i in (0, 2)))
    # at moments of the recording itself, however long loading takes on a loaded machine
    for i, t in enumerate((0.0, 0.7, 2.0)):
        name = f"recw{i}"
        out.append(Case("signals", f"record: SIGINT {t} s after its first frame set is on disk",
                        record_argv(d / name, "--writers", "2", seconds="5", source="sim:3"), "interrupt", "frame sets",
                        outputs=[name], signal_after=t, signal_when=f"{name}/take.toml", timeout=90,
                        post=lambda cd, p, name=name: _layout_ok(cd / name)))
    out.append(Case("signals", "record: SIGTERM at 1.5 s", record_argv(d / "recT", seconds="5"), "interrupt", "frame sets",
                    outputs=["recT"], signal_after=1.5, signum=signal.SIGTERM, timeout=60, post=lambda cd, p: _layout_ok(cd / "recT")))
    for t in (1.5, 4.0):
        name = f"ing{t}"
        out.append(Case("signals", f"ingest: SIGINT at {t} s", ingest_argv(base.footage, base.take / "rig.toml", d / name), "interrupt",
                        "interrupted", outputs=[name], signal_after=t, timeout=60, post=lambda cd, p, name=name: _layout_ok(cd / name)))
    out.append(Case("signals", "ingest: SIGTERM at 3 s", ingest_argv(base.footage, base.take / "rig.toml", d / "ingT"), "interrupt",
                    "interrupted", outputs=["ingT"], signal_after=3.0, signum=signal.SIGTERM, timeout=60,
                    post=lambda cd, p: _layout_ok(cd / "ingT")))
    for t, sig in ((6.0, signal.SIGINT), (20.0, signal.SIGTERM)):
        out.append(Case("signals", f"reconstruct: {signal.Signals(sig).name} at {t} s", recon_argv(base.take, d / f"out{t}"), "interrupt",
                        "--resume", outputs=[f"out{t}"], signal_after=t, signum=sig, timeout=120))
    return out


def _same_output(a: Path, b: Path) -> str | None:
    """Why the reconstruction outputs ``a`` and ``b`` differ (meshes, poses, body), or None."""
    import json

    import numpy as np

    from toolkit.mesh import read_mesh

    for sub in ("meshes", "meshes_stc"):
        na = sorted(p.name for p in (a / sub).glob("*.ply"))
        nb = sorted(p.name for p in (b / sub).glob("*.ply"))
        if na != nb:
            return f"{sub}/: {nb} where the uninterrupted run has {na}"
        for n in na:
            va, vb = read_mesh(a / sub / n).V, read_mesh(b / sub / n).V
            if va.shape != vb.shape or not np.allclose(va, vb, atol=1e-9, rtol=0):
                return f"{sub}/{n} differs from the uninterrupted run's"
    for name in ("poses.json", "body.json"):
        if not (b / name).is_file():
            return f"no {name}"
        if json.loads((a / name).read_text()) != json.loads((b / name).read_text()):
            return f"{name} differs from the uninterrupted run's"
    return None


def _resume_check(base: Base, name: str) -> Callable:
    def post(cd: Path, p) -> str | None:
        out = cd / name
        if p.returncode == 0:  # finished before the kill
            return _same_output(base.recon, out)
        r = run_cli(recon_argv(base.take, out, "--resume"), timeout=1800)
        if r.returncode != 0:
            return f"--resume: exit {r.returncode}: {r.stderr.strip().splitlines()[-1:] if r.stderr.strip() else ''}"
        return _same_output(base.recon, out)
    return post


@case("signals")
def faults_kill_resume(d: Path, base: Base) -> list[Case]:
    """SIGKILL of reconstruct (mid-fit, and once the fit is written), then --resume: the
    output equals the uninterrupted run's (``base.recon``, same take and options)."""
    if not base.has_recon:
        return []
    out = []
    for tag, after, when in (("mid-fit (10 s)", 10.0, None), ("after the fit (.work/fit.json)", None, "k2/.work/fit.json")):
        name = "k1" if when is None else "k2"
        out.append(Case("signals", f"reconstruct: SIGKILL {tag}, then --resume", recon_argv(base.take, d / name), "killed", "",
                        outputs=[name], signal_after=after, signal_when=when, signum=signal.SIGKILL, timeout=900,
                        post=_resume_check(base, name)))
    return out


@case("concurrency")
def faults_lock(d: Path, base: Base) -> list[Case]:
    out = []
    run_cli(record_argv(d / "rec", source="sim:2"), check=True)
    out.append(Case("concurrency", "two record --overwrite into one take", record_argv(d / "rec", "--overwrite", seconds="3", source="sim:2"),
                    "lock", "rec", outputs=["rec"], timeout=60, fast=True,
                    concurrent=record_argv(d / "rec", "--overwrite", seconds="3", source="sim:2")))
    # footage long enough (120 frames) that the first ingest still holds the take when the
    # second has loaded Python
    long = d / "footage_long"
    shutil.copytree(base.footage / "background", long / "background")
    for cam_dir in sorted(p for p in base.footage.iterdir() if p.is_dir() and p.name != "background"):
        (long / cam_dir.name).mkdir(parents=True)
        frames = sorted(cam_dir.glob("*.png"))
        for k in range(120):
            os.link(frames[k % len(frames)], long / cam_dir.name / f"{k:06d}.png")
    out.append(Case("concurrency", "two ingest into one take", ingest_argv(long, base.take / "rig.toml", d / "ing"),
                    "lock", "ing", outputs=["ing"], timeout=120,
                    concurrent=ingest_argv(long, base.take / "rig.toml", d / "ing", "--overwrite")))
    # long enough (40 frames) that the first still holds the session when the second has loaded Python
    sim = ["simulate", "--actor", "template", "--out", str(d / "sim"), "--frames", "40", "--size", "48x48", "--cameras", "3", "--init-frames", "1",
           "--resolution", "8", "--calibration-frames", "0", "--hidden-cameras", "0", "--quiet", "--overwrite"]
    out.append(Case("concurrency", "two simulate --overwrite into one session", sim, "lock", "sim", outputs=["sim"], timeout=90,
                    concurrent=sim))
    out.append(Case("concurrency", "two reconstruct into one output", recon_argv(base.take, d / "out"), "lock", "out",
                    outputs=["out"], timeout=400, concurrent=recon_argv(base.take, d / "out")))
    # a stale lock of a dead process does not block
    (d / ".stale.lock").write_text("999999999\n")
    out.append(Case("concurrency", "a stale lock file of a dead process", record_argv(d / "stale", source="sim:2"), "ok", "",
                    outputs=["stale"], timeout=60))
    return out


# -- the runner ----------------------------------------------------------------------------
def fingerprint(root: Path, skip: list[Path]) -> dict[str, str]:
    """Path -> content hash (or link target) of every entry under ``root`` outside ``skip``."""
    out: dict[str, str] = {}
    skip_s = [str(s) for s in skip]

    def skipped(p: str) -> bool:
        for s in skip_s:
            parent, name = os.path.split(s)
            if p == s or p.startswith(s + os.sep):
                return True
            # lock files and staging siblings of an output: .NAME.lock, .NAME.new-*, .NAME.old-*
            if os.path.dirname(p) == parent and os.path.basename(p).startswith(f".{name}."):
                return True
            if p.startswith(os.path.join(parent, f".{name}.")):
                return True
        return False

    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = os.path.join(dirpath, n)
            if skipped(p):
                continue
            try:
                st = os.lstat(p)
            except OSError:
                continue
            if os.path.islink(p):
                out[p] = "link:" + os.readlink(p)
            elif os.path.isfile(p) and not n.endswith(".png") or (n.endswith(".png") and st.st_size < 200000):
                try:
                    with open(p, "rb", opener=lambda q, fl: os.open(q, fl | os.O_NONBLOCK)) as f:
                        out[p] = hashlib.sha1(f.read() if os.path.isfile(p) else b"").hexdigest() if os.path.isfile(p) else "special"
                except OSError:
                    out[p] = "unreadable"
            else:
                out[p] = "dir" if os.path.isdir(p) else f"special:{st.st_size}"
        dirnames[:] = [x for x in dirnames if not skipped(os.path.join(dirpath, x))]
    return out


def _default_signals() -> None:
    """In the child: SIGINT and SIGTERM as in a terminal (a shell's background job, as
    this campaign may be, starts with SIGINT ignored, and children would inherit that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def run_case(c: Case, cd: Path, watch: list[Path], *, timeout_factor: float = 1.0) -> tuple[str, str]:
    """Run one case in the folder ``cd``; ``watch``: folders nothing may change in outside
    the case's outputs. ``timeout_factor`` stretches the case's timeout (a machine under
    heavy load: a hang is then a command that does not end in that much longer)."""
    timeout = c.timeout * timeout_factor
    skip = [cd / o for o in c.outputs]
    before = {str(w): fingerprint(w, skip) for w in watch}
    env = _env()
    argv = [PY, "-m", "studiocap", *c.argv]
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cd, env=env,
                            start_new_session=True, preexec_fn=_default_signals)
    other = None
    if c.concurrent is not None:
        # the second command starts once the first holds the output's lock (.NAME.lock with
        # its pid beside the output): truly concurrent however loaded the machine is
        out0 = cd / c.outputs[0]
        lock = out0.with_name(f".{out0.name}.lock")
        t_end = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < t_end:
            try:
                if lock.read_text().strip() == str(proc.pid):
                    break
            except OSError:
                pass
            time.sleep(0.01)
        other = subprocess.Popen([PY, "-m", "studiocap", *c.concurrent], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True, cwd=cd, env=env, start_new_session=True, preexec_fn=_default_signals)
    if c.signal_after is not None or c.signal_when is not None:
        def send() -> None:
            if c.signal_when is not None:  # at a moment of the run: when its file appears (then signal_after later)
                while proc.poll() is None and not os.path.lexists(cd / c.signal_when):
                    time.sleep(0.02)
            time.sleep(c.signal_after or 0.0)  # without signal_when: from the process's start
            if proc.poll() is None:
                os.kill(proc.pid, c.signum)
        threading.Thread(target=send, daemon=True).start()
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        if other is not None:
            os.killpg(other.pid, signal.SIGKILL)
            other.communicate()
        return "hang", f"no end within {timeout:.0f} s"
    o_out, o_err, o_rc = "", "", None
    if other is not None:
        try:
            o_out, o_err = other.communicate(timeout=timeout)
            o_rc = other.returncode
        except subprocess.TimeoutExpired:
            os.killpg(other.pid, signal.SIGKILL)
            other.communicate()
            return "hang", "the second command did not end"
    dt = time.monotonic() - t0
    rc = proc.returncode
    p = subprocess.CompletedProcess(argv, rc, stdout, stderr)
    after = {str(w): fingerprint(w, skip) for w in watch}
    changed = []
    for w in watch:
        b, a = before[str(w)], after[str(w)]
        changed += [f"-{k}" for k in b.keys() - a.keys()] + [f"+{k}" for k in a.keys() - b.keys()]
        changed += [f"~{k}" for k in b.keys() & a.keys() if b[k] != a[k]]
    if "Traceback" in stderr or "Traceback" in o_err:
        tb = (stderr if "Traceback" in stderr else o_err).strip().splitlines()
        if "/studiocap/" not in "\n".join(tb):  # no frame of the package: Python's own start-up (site, runpy)
            where = next((ln.strip() for ln in reversed(tb) if ln.strip().startswith("File ")), "?")
            return "traceback", f"in Python's own start-up, before studiocap's first line ({where[:100]}): {tb[-1][:60]}"
        return "traceback", tb[-1][:160]
    if changed:
        return "outside", f"{len(changed)} change(s) outside the output: {changed[:3]}"
    err_lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    last = err_lines[-1] if err_lines else ""
    needle = c.needle.lower()
    try:
        post = c.post(cd, p) if c.post is not None else None
    except Exception as exc:  # noqa: BLE001 - a check of the campaign itself failed: say so, go on
        return "other", f"the case's check failed: {type(exc).__name__}: {exc}"
    info = f"exit {rc}, {dt:.1f} s: {last[:150]}"
    if c.expect == "lock":
        rcs = sorted([rc, o_rc])
        msgs = (stderr + o_err).lower()
        if rcs == [0, 2] and "lock" in msgs or rcs == [0, 2] and "another" in msgs:
            return "pass", f"one ran, one refused: {[ln for ln in (stderr + o_err).splitlines() if 'error' in ln][:1]}"
        if rcs == [0, 0]:
            return "silent", "both reported success"
        return "other", f"exits {rcs}: {last[:120]} / {o_err.strip().splitlines()[-1:]}"
    if c.expect == "error":
        if rc == 0:
            return "silent", f"exit 0 where a refusal was due ({stdout.strip()[-100:]!r})"
        if rc != 2:
            return "other", info
        errs = [ln for ln in err_lines if ": error: " in ln]
        if len(errs) != 1:
            return "unnamed", f"not one error line: {err_lines[-2:]}"
        if needle and needle not in errs[0].lower():
            return "unnamed", f"does not name {c.needle!r}: {errs[0][:160]}"
        return "pass", info
    if c.expect == "okerr":
        if rc == 2:
            errs = [ln for ln in err_lines if ": error: " in ln]
            if len(errs) != 1 or (needle and needle not in errs[0].lower()):
                return "unnamed", info
            return "pass", info
        if rc != 0:
            return "other", info
        return ("silent", post) if post else ("pass", info)
    if c.expect == "ok":
        if rc != 0:
            return "other", info
        return ("silent", post) if post else ("pass", info)
    if c.expect == "warn":
        if rc == 2:
            errs = [ln for ln in err_lines if ": error: " in ln]
            if len(errs) == 1 and (not needle or needle in errs[0].lower()):
                return ("silent", post) if post and not post.startswith("no take") else ("pass", "refused: " + info)
            return "unnamed", info
        if rc != 0:
            return "other", info
        if post:
            return "silent", post
        warned = [ln for ln in err_lines if "warning" in ln.lower() or needle and needle in ln.lower()]
        if not warned:
            return "silent", f"exit 0 without a word ({stdout.strip()[-80:]!r})"
        return "pass", "warned: " + warned[0][:150]
    if c.expect == "killed":  # SIGKILL: no word is possible; the case's check judges what is left
        if rc not in (0, -signal.SIGKILL):
            return "other", info
        return ("silent", post) if post else ("pass", ("finished before the kill; " if rc == 0 else "killed; ") + "check passed")
    if c.expect == "interrupt":
        if rc == 0:  # finished before the signal, or as it came (its work done, its status decided)
            return ("silent", post) if post else ("pass", f"finished, not interrupted ({dt:.1f} s); its check passed")
        if rc == -c.signum and not stderr.strip():  # before Python had installed any handler
            left = [o for o in c.outputs if os.path.lexists(cd / o)]
            return ("outside", f"wrote {left}") if left else ("pass", f"ended by the signal before Python ran ({dt:.2f} s); "
                                                                      "nothing written, nothing printed")
        if rc != 130:
            return "other", info
        if "nothing was written" in stderr:  # interrupted while loading or before its work began
            left = [o for o in c.outputs if os.path.lexists(cd / o)]
            return ("outside", f"wrote {left} before it started") if left else ("pass", "interrupted while loading: " + info)
        if needle and needle.lower() not in stderr.lower():
            return "silent", f"interrupted without saying what was kept: {last[:120]}"
        return ("silent", post) if post else ("pass", info)
    return "other", f"unknown expectation {c.expect}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", default="/tmp/h19/campaign", help="work folder (default /tmp/h19/campaign)")
    ap.add_argument("--only", default=None, help="run only the cases whose name contains this")
    ap.add_argument("--class", dest="cls", default=None, help="run only this class of cases")
    ap.add_argument("--fast", action="store_true", help="the quick cases only (no reconstruction output needed)")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    ap.add_argument("--timeout-factor", type=float, default=1.0,
                    help="stretch every case's timeout by this factor (a heavily loaded machine)")
    args = ap.parse_args(argv)
    work = Path(args.work)
    base = Base(work / "base")
    base.build(recon=not args.fast)
    # --list builds the cases in a folder of its own: never under a campaign that is running
    runs = work / ("runs-list" if args.list else "runs")
    shutil.rmtree(runs, ignore_errors=True)
    runs.mkdir(parents=True)
    canary = runs / "canary"
    canary.mkdir()
    (canary / "file.txt").write_text("canary: must survive every case\n")
    (canary / "sub").mkdir()
    (canary / "sub" / "data.bin").write_bytes(os.urandom(64))
    cases: list[tuple[Case, Path]] = []
    for fn in CASES:
        if args.cls and args.cls.lower() not in (c.lower() for c in CLASSES[fn.__name__]):
            continue  # its set-up (simulations, recordings) is not needed
        cd = runs / fn.__name__
        cd.mkdir()
        got = fn(cd, base)
        for c in got if isinstance(got, list) else [got]:
            if args.fast and not c.fast:
                continue
            if args.only and args.only.lower() not in c.name.lower():
                continue
            if args.cls and args.cls.lower() != c.cls.lower():
                continue
            cases.append((c, cd))
    if args.list:
        for c, _ in cases:
            print(f"{c.cls:24s} {c.name}")
        shutil.rmtree(runs, ignore_errors=True)
        return 0
    results: list[tuple[Case, str, str]] = []
    for c, cd in cases:
        if c.needle == "" and c.expect == "error":
            c.needle = ""
        try:
            verdict, info = run_case(c, cd, [canary, base.root, cd], timeout_factor=args.timeout_factor)
        except Exception as exc:  # noqa: BLE001 - the campaign goes on
            verdict, info = "other", f"campaign error: {type(exc).__name__}: {exc}"
        results.append((c, verdict, info))
        print(f"{verdict:9s} [{c.cls}] {c.name}: {info}", flush=True)
    verdicts = ("pass", "traceback", "hang", "silent", "unnamed", "outside", "other")
    table: dict[str, dict[str, int]] = {}
    for c, v, _ in results:
        table.setdefault(c.cls, dict.fromkeys(verdicts, 0))[v] += 1
    print()
    print(f"{'class':26s}" + "".join(f"{v:>10s}" for v in ("cases", *verdicts)))
    tot = dict.fromkeys(verdicts, 0)
    for cls, row in table.items():
        n = sum(row.values())
        print(f"{cls:26s}{n:10d}" + "".join(f"{row[v]:10d}" for v in verdicts))
        for v in verdicts:
            tot[v] += row[v]
    print(f"{'total':26s}{sum(tot.values()):10d}" + "".join(f"{tot[v]:10d}" for v in verdicts))
    return 0 if tot["pass"] == len(results) else 1


if __name__ == "__main__":
    sys.exit(main())
