"""Property-based hardening of every file reader: mutated valid files give one clear error.

Readers: rig.toml and every rig format of ``rig convert`` (anipose, caliscope, Qualisys,
Vicon, bioCV, OpenCV, EasyMocap, OpenCap), board.toml and caliscope's charuco.toml,
take.toml, sync.csv, caliscope's timestamps.csv, the points file, body.json, poses.json,
keypoints3d.json and OpenPose keypoint JSON.

Each reader gets a valid file written by its own writer, then hypothesis mutates it:
a value replaced by a value of another type (integer, float, NaN, infinity, string,
boolean, array, table), a key deleted, the bytes truncated, or garbage and non-UTF-8
bytes inserted. The reader must either accept the file or raise ``ValueError`` or
``OSError`` whose message names the file; never another exception, never a hang, and
never a rig with NaN in it. This is the class of input that the command line turns
into a one-line error with exit status 2.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from calib.boards import Board, read_board, write_board
from ingest.take import Take
from toolkit.camera import Rig, look_at
from toolkit.rig_file import read_rig, write_rig

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

#: Replacement values of every TOML type (and the floats that break strict readers).
VALUES = st.one_of(
    st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.booleans(), st.lists(st.integers(-5, 5), max_size=4), st.lists(st.floats(), max_size=4),
    st.dictionaries(st.text(min_size=1, max_size=4), st.integers(), max_size=2), st.just([]),
    st.just([[1.0, 2.0], [3.0]]), st.just(10**9), st.just(-1), st.just(0),
)


def _paths(doc, prefix=()):
    """Every (path, value) in a nested TOML document (tables and arrays of scalars)."""
    for k, v in doc.items():
        p = prefix + (k,)
        yield p
        if isinstance(v, dict):
            yield from _paths(v, p)


def _set(doc, path, value):
    d = doc
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


def _delete(doc, path):
    d = doc
    for k in path[:-1]:
        d = d[k]
    del d[path[-1]]


def _dump(doc) -> bytes:
    def clean(x):  # tomli_w cannot write NaN-keyed or None values; keep what TOML can hold
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, list):
            return [clean(v) for v in x]
        return x

    return tomli_w.dumps(clean(doc)).encode()


@st.composite
def mutations(draw, doc_bytes: bytes):
    doc = tomllib.loads(doc_bytes.decode())
    kind = draw(st.sampled_from(["replace", "delete", "truncate", "garbage", "non-utf8"]))
    paths = list(_paths(doc))
    if kind == "replace":
        _set(doc, draw(st.sampled_from(paths)), draw(VALUES))
        return _dump(doc)
    if kind == "delete":
        _delete(doc, draw(st.sampled_from(paths)))
        return _dump(doc)
    if kind == "truncate":
        return doc_bytes[: draw(st.integers(0, len(doc_bytes) - 1))]
    at = draw(st.integers(0, len(doc_bytes)))
    junk = draw(st.binary(min_size=1, max_size=8)) if kind == "garbage" else b"\xff\xfe\x80"
    return doc_bytes[:at] + junk + doc_bytes[at:]


def _accepts_or_names_the_file(read, path: Path):
    try:
        return read(path)
    except (ValueError, OSError) as exc:
        msg = str(exc)
        assert str(path) in msg or path.name in msg, f"the error does not name the file: {msg!r}"
        assert "\n" not in msg.strip(), f"not one line: {msg!r}"
        return None


def _valid_rig() -> Rig:
    return Rig(error_px=0.21, cameras=tuple(look_at(f"c{i}", [3 * math.cos(a), 3 * math.sin(a), 1.5], [0, 0, 1], size=(64, 48), focal_px=60)
                     for i, a in enumerate(np.linspace(0, 2 * math.pi, 3, endpoint=False))))


@pytest.fixture(scope="module")
def rig_bytes(tmp_path_factory) -> bytes:
    p = tmp_path_factory.mktemp("rig") / "rig.toml"
    write_rig(_valid_rig(), p)
    return p.read_bytes()


@pytest.fixture(scope="module")
def board_bytes(tmp_path_factory) -> bytes:
    p = tmp_path_factory.mktemp("board") / "board.toml"
    write_board(Board("charuco", 5, 7, 0.04, marker_length_m=0.03, dictionary="DICT_5X5_100"), p)
    return p.read_bytes()


@SETTINGS
@given(data=st.data())
def test_mutated_rig_files(rig_bytes, tmp_path, data):
    p = tmp_path / "rig.toml"
    p.write_bytes(data.draw(mutations(rig_bytes)))
    rig = _accepts_or_names_the_file(read_rig, p)
    if rig is not None:  # what is accepted is a usable rig
        for cam in rig:
            assert np.all(np.isfinite(cam.K)) and np.all(np.isfinite(cam.R)) and np.all(np.isfinite(cam.t))
            assert cam.width > 0 and cam.height > 0


@SETTINGS
@given(data=st.data())
def test_mutated_board_files(board_bytes, tmp_path, data):
    p = tmp_path / "board.toml"
    p.write_bytes(data.draw(mutations(board_bytes)))
    board = _accepts_or_names_the_file(read_board, p)
    if board is not None:
        assert board.squares_x >= 2 and board.squares_y >= 2 and board.square_length_m > 0


@pytest.fixture(scope="module")
def take_dir(tmp_path_factory) -> Path:
    from ingest.take import TakeWriter

    root = tmp_path_factory.mktemp("take") / "take"
    rig = _valid_rig()
    with TakeWriter(root, rig, fps=25.0, init_frames=[0]) as w:
        for f in range(2):
            for cam in rig:
                w.write_image(cam.name, f, np.full((48, 64, 3), 40 * f, np.uint8))
    return root


@SETTINGS
@given(data=st.data())
def test_mutated_take_files(take_dir, tmp_path, data):
    import shutil

    root = tmp_path / "t"
    if root.exists():
        shutil.rmtree(root)
    shutil.copytree(take_dir, root)
    toml = root / "take.toml"
    toml.write_bytes(data.draw(mutations(toml.read_bytes())))

    def open_and_validate(p):
        take = Take.open(p.parent)
        take.validate()
        assert take.frames >= 0 and take.fps > 0
        assert all(0 <= f < take.frames for f in take.init_frames)
        return take

    _accepts_or_names_the_file(open_and_validate, toml)


def test_readers_refuse_a_named_pipe_without_blocking(tmp_path):
    import os

    fifo = tmp_path / "rig.toml"
    os.mkfifo(fifo)
    for read in (read_rig, read_board):
        with pytest.raises((ValueError, OSError), match="rig.toml"):
            read(fifo)


# -- JSON readers, the points file, sync.csv and the rig formats of other tools ----------
JSON_VALUES = st.one_of(
    st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8), st.booleans(),
    st.none(), st.lists(st.integers(-3, 3), max_size=4), st.just([[1.0, 2.0], [3.0]]), st.just({"a": 1}), st.just([]),
    st.just(10**9), st.just(-1),
)


def _json_paths(x, prefix=()):
    """Every path (keys and list indices) into a JSON document, lists sampled (at most 3 items)."""
    if isinstance(x, dict):
        for k, v in x.items():
            yield prefix + (k,)
            yield from _json_paths(v, prefix + (k,))
    elif isinstance(x, list):
        for i in sorted({0, len(x) // 2, len(x) - 1}) if x else []:
            yield prefix + (i,)
            yield from _json_paths(x[i], prefix + (i,))


@st.composite
def json_mutations(draw, doc_bytes: bytes):
    import json

    doc = json.loads(doc_bytes)
    kind = draw(st.sampled_from(["replace", "delete", "truncate", "garbage", "non-utf8"]))
    paths = list(_json_paths(doc))
    if kind in ("replace", "delete") and paths:
        path = draw(st.sampled_from(paths))
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        if kind == "replace":
            parent[path[-1]] = draw(JSON_VALUES)
        else:
            del parent[path[-1]]
        return json.dumps(doc).encode()  # NaN and Infinity as the non-strict tokens
    if kind == "truncate":
        return doc_bytes[: draw(st.integers(0, len(doc_bytes) - 1))]
    at = draw(st.integers(0, len(doc_bytes)))
    junk = draw(st.binary(min_size=1, max_size=8)) if kind == "garbage" else b"\xff\xfe\x80"
    return doc_bytes[:at] + junk + doc_bytes[at:]


@pytest.fixture(scope="module")
def json_files(tmp_path_factory) -> dict[str, bytes]:
    from ingest.keypoints.openpose import write_openpose_frame
    from ingest.keypoints.protocol import Keypoints2D
    from toolkit.body.model import PARAM_NAMES, BodyModel, BodyShape, write_body_json, write_poses_json
    from toolkit.body.skeleton import JOINT_NAMES

    d = tmp_path_factory.mktemp("json")
    model = BodyModel(resolution=8)
    write_body_json(d / "body.json", model, BodyShape.identity(model))
    write_poses_json(d / "poses.json", np.zeros((2, len(PARAM_NAMES))), np.zeros((2, len(JOINT_NAMES), 3)))
    uv = np.array([[10.0, 20.0], [np.nan, np.nan], [30.5, 40.0]])
    write_openpose_frame(d / "kp.json", [Keypoints2D(uv, np.array([0.9, 0.0, 0.5]))])
    from toolkit.fit.keypoints3d_file import Keypoints3DFrame, write_keypoints3d

    pts = np.array([[0.1, 0.2, 1.0], [np.nan, np.nan, np.nan], [0.3, -0.2, 0.9]])
    write_keypoints3d(d / "keypoints3d.json", ["a", "b", "c"],
                      [Keypoints3DFrame(f, pts, np.array([0.9, 0.0, 0.7]), {"c0": 1.5}) for f in (0, 1, 2)])
    return {n: (d / n).read_bytes() for n in ("body.json", "poses.json", "kp.json", "keypoints3d.json")}


def _json_reader(name):
    from ingest.keypoints.openpose import read_openpose_frame
    from toolkit.body.model import read_body_json, read_poses_json
    from toolkit.fit.keypoints3d_file import read_keypoints3d

    return {"body.json": read_body_json, "poses.json": read_poses_json, "kp.json": read_openpose_frame,
            "keypoints3d.json": read_keypoints3d}[name]


@SETTINGS
@given(data=st.data(), name=st.sampled_from(["body.json", "poses.json", "kp.json", "keypoints3d.json"]))
def test_mutated_json_files(json_files, tmp_path, data, name):
    p = tmp_path / name
    p.write_bytes(data.draw(json_mutations(json_files[name])))
    got = _accepts_or_names_the_file(_json_reader(name), p)
    if got is not None and name == "kp.json":
        for kp in got:
            ok = np.isfinite(kp.uv).all(axis=1)
            assert np.all(np.isfinite(kp.confidence)) and np.all(kp.confidence[~ok] == 0)
    if got is not None and name == "keypoints3d.json":  # what is accepted is what was meant
        frames = [f.frame for f in got.frames]
        assert all(type(f) is int and f >= 0 for f in frames) and len(set(frames)) == len(frames)
        for f in got.frames:
            seen = np.isfinite(f.points).all(axis=1)
            assert np.all(np.abs(f.points[seen]) <= 1e4) and np.all((f.confidence >= 0) & (f.confidence <= 1))


CHARUCO_TOML = (b'columns = 4\nrows = 5\nboard_height = 11.0\nboard_width = 8.5\ndictionary = "DICT_4X4_1000"\n'
                b'units = "inch"\naruco_scale = 0.75\nsquare_size_override_cm = 5.4\ninverted = true\n'
                b'legacy_pattern = false\n')


@SETTINGS
@given(data=st.data())
def test_mutated_caliscope_charuco_toml(tmp_path, data):
    """caliscope's board file (read by calibrate --board): a board that is accepted is a usable one."""
    p = tmp_path / "charuco.toml"
    p.write_bytes(data.draw(mutations(CHARUCO_TOML)))
    board = _accepts_or_names_the_file(read_board, p)
    if board is not None:
        assert isinstance(board.squares_x, int) and isinstance(board.squares_y, int)
        assert 1e-3 <= board.marker_length_m < board.square_length_m <= 1.0


@SETTINGS
@given(data=st.data())
def test_mutated_timestamps_csv(tmp_path, data):
    """caliscope's timestamps.csv (read by calibrate where the footage has one)."""
    from calib.pipeline import read_timestamps

    text = b"sync_index,cam_id,frame_time\n0,0,10.5\n0,1,10.51\n1,0,10.54\n1,1,10.55\n"
    p = tmp_path / "timestamps.csv"
    p.write_bytes(data.draw(text_mutations(text)))
    got = _accepts_or_names_the_file(lambda q: read_timestamps(q, ["cam_0", "cam_1"]), p)
    if got is not None:
        assert all(np.all(v >= 0) for v in got.values())


POINTS_TOML = b"""format = "studiocap-points/1"

[points]
a = [0.0, 0.0, 0.0]
b = [1.0, 0.0, 0.0]
c = [0.0, 1.0, 0.5]

[cameras.c0]
a = [10.0, 20.0]
b = [30.0, 21.0]

[cameras.c1]
c = [5.0, 6.0]
"""


@SETTINGS
@given(data=st.data())
def test_mutated_points_files(tmp_path, data):
    from calib.points import read_points

    p = tmp_path / "points.toml"
    p.write_bytes(data.draw(mutations(POINTS_TOML)))
    pts = _accepts_or_names_the_file(read_points, p)
    if pts is not None:
        assert all(np.all(np.isfinite(v)) and v.shape == (3,) for v in pts.points.values())
        assert all(np.all(np.isfinite(v)) and v.shape == (2,) for c in pts.cameras.values() for v in c.values())


@SETTINGS
@given(data=st.data())
def test_mutated_sync_csv(tmp_path, data):
    from ingest.take.format import format_sync_rows, parse_sync_csv

    text = format_sync_rows([(0, "c0", 1000, 7), (0, "c,1", 1001, 7), (1, "c0", 41000, 8)], header=True).encode()
    at = data.draw(st.integers(0, len(text)))
    junk = data.draw(st.one_of(st.binary(min_size=1, max_size=6), st.just(b"\xff\xfe"), st.just(b"\n1,c0,x,2\n"),
                               st.just(b'"'), st.just(b",,,,")))
    mutated = data.draw(st.sampled_from([text[:at], text[:at] + junk + text[at:]]))
    p = tmp_path / "sync.csv"
    p.write_bytes(mutated)
    rows = _accepts_or_names_the_file(lambda q: parse_sync_csv(q, frames=2), p)
    if rows is not None:
        assert all(isinstance(r[1], str) and isinstance(r[2], int) for r in rows)


@pytest.fixture(scope="module")
def other_rig_files(tmp_path_factory) -> dict[str, tuple[str, bytes]]:
    from calib.formats import write_rig_any

    d = tmp_path_factory.mktemp("formats")
    got = {}
    for fmt, name in (("anipose", "calibration.toml"), ("caliscope", "camera_array.toml")):
        write_rig_any(_valid_rig(), d / name, fmt)
        got[fmt] = (name, (d / name).read_bytes())
    return got


@SETTINGS
@given(data=st.data(), fmt=st.sampled_from(["anipose", "caliscope"]))
def test_mutated_rig_files_of_other_tools(other_rig_files, tmp_path, data, fmt):
    from calib.formats import read_rig_any

    name, raw = other_rig_files[fmt]
    p = tmp_path / name
    p.write_bytes(data.draw(mutations(raw)))
    rig = _accepts_or_names_the_file(lambda q: read_rig_any(q, fmt), p)
    if rig is not None:
        for cam in rig:
            assert np.all(np.isfinite(cam.K)) and np.all(np.isfinite(cam.R)) and np.all(np.isfinite(cam.t))


#: The text and binary rig formats besides the TOML ones, and the name each is written as.
OTHER_FORMATS = {"qualisys": "rig.qca.txt", "vicon": "rig.xcp", "biocv": "biocv", "opencv": "opencv",
                 "easymocap": "easymocap", "opencap": "opencap"}
_NUMBER = rb"-?\d+(\.\d+)?([eE][-+]?\d+)?"
#: What a number of a text file may be replaced by: out of range, not finite, not a number, broken syntax.
_TEXT_VALUES = [b"nan", b"inf", b"-inf", b".nan", b"1e308", b"-1e308", b"1e-320", b"-1", b"0",
                b"99999999999999999999", b"abc", b"", b'"', b"<", b"]", b"{", b"\xff"]


@st.composite
def text_mutations(draw, raw: bytes):
    """A file's bytes with one number replaced, a line deleted, cut short, or junk inserted."""
    import re

    kind = draw(st.sampled_from(["number", "number", "line", "truncate", "garbage", "non-utf8"]))
    numbers = list(re.finditer(_NUMBER, raw))
    if kind == "number" and numbers:
        m = draw(st.sampled_from(numbers))
        return raw[:m.start()] + draw(st.sampled_from(_TEXT_VALUES)) + raw[m.end():]
    if kind == "line":
        lines = raw.split(b"\n")
        del lines[draw(st.integers(0, len(lines) - 1))]
        return b"\n".join(lines)
    if kind == "truncate":
        return raw[: draw(st.integers(0, len(raw) - 1))]
    at = draw(st.integers(0, len(raw)))
    junk = draw(st.binary(min_size=1, max_size=8)) if kind == "garbage" else b"\xff\xfe\x80"
    return raw[:at] + junk + raw[at:]


@pytest.fixture(scope="module")
def written_rigs(tmp_path_factory) -> dict[str, tuple[Path, dict[str, bytes]]]:
    """Each format's rig as its writer writes it: the path to read, and the bytes of every file."""
    from calib.formats import write_rig_any

    got = {}
    for fmt, name in OTHER_FORMATS.items():
        p = tmp_path_factory.mktemp(fmt) / name
        write_rig_any(_valid_rig(), p, fmt)
        files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
        got[fmt] = (p, {str(f.relative_to(p.parent)): f.read_bytes() for f in files})
    return got


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), fmt=st.sampled_from(sorted(OTHER_FORMATS)))
def test_mutated_rig_files_of_every_other_format(written_rigs, tmp_path, data, fmt):
    """Qualisys and Vicon XML, bioCV text, OpenCV and EasyMocap FileStorage YAML, OpenCap pickles:
    one file of the rig mutated, the reader accepts it or names the file in one line. The
    OpenCV ones once crashed the process (OpenCV's matrix reader on a matrix without cols)."""
    import warnings

    from calib.formats import read_rig_any

    written, files = written_rigs[fmt]
    for rel, raw in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(raw)
    victim = data.draw(st.sampled_from(sorted(files)))
    (tmp_path / victim).write_bytes(data.draw(text_mutations(files[victim])))
    p = tmp_path / written.name
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a reader may warn of what it drops (a shear, a skew)
        rig = _accepts_or_names_the_file(lambda q: read_rig_any(q, fmt), p)
    if rig is not None:
        for cam in rig:
            assert np.all(np.isfinite(cam.K)) and np.all(np.isfinite(cam.R)) and np.all(np.isfinite(cam.t))
            assert np.all(np.isfinite(cam.dist))
