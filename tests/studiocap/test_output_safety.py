"""Outputs never written over their inputs, through links, or outside their folder (session 11's sweep).

Each case is a user's mistake found by running the command line on bad input: a rig
whose camera name climbs out of the output, a reconstruction into a folder of someone
else's meshes or through a link, renders into the take, a take written over its own
footage, an evaluation over the poses it reads, a device node replaced by a file, a
stray image number that made a take of 10^20 frames. All are refused before anything
is written, naming the path.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from toolkit.camera import Camera, Rig
from toolkit.fileio import atomic_write, check_output_location, check_real_folders, scan_image_folder


def _rig(name: str = "c0") -> Rig:
    K = [[300.0, 0, 160.0], [0, 300.0, 120.0], [0, 0, 1]]
    return Rig(cameras=(Camera(name, size=(320, 240), K=K, R=np.eye(3), t=[0.0, 0.0, 3.0]),))


def test_output_location_is_never_an_input_nor_inside_one(tmp_path):
    take = tmp_path / "take"
    (take / "images").mkdir(parents=True)
    check_output_location(tmp_path / "out", {"take": take})  # beside it: fine
    with pytest.raises(ValueError, match="is the take itself"):
        check_output_location(take, {"take": take})
    with pytest.raises(ValueError, match="lies inside the take"):
        check_output_location(take / "images" / "rec", {"take": take})
    with pytest.raises(ValueError, match="holds the footage"):
        check_output_location(tmp_path, {"footage": take}, replaces=True)
    with pytest.raises(ValueError, match="filesystem root"):
        check_output_location("/", {})
    link = tmp_path / "link"
    link.symlink_to(take, target_is_directory=True)
    with pytest.raises(ValueError, match="is the take itself"):  # links are resolved
        check_output_location(link, {"take": take})
    (tmp_path / "out" / "meshes").mkdir(parents=True)
    (tmp_path / "out" / "c0").symlink_to(take, target_is_directory=True)
    check_real_folders(tmp_path / "out", ["meshes"])
    with pytest.raises(ValueError, match="c0: is a symbolic link"):
        check_real_folders(tmp_path / "out", ["meshes", "c0"])


def test_atomic_write_refuses_a_device_fifo_or_folder(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(OSError, match="not a regular file"):
        atomic_write(fifo, b"x")
    assert fifo.exists() and not fifo.is_file()  # the node is still there
    with pytest.raises(OSError, match="is a folder"):
        atomic_write(tmp_path, b"x")
    target = tmp_path / "t.txt"
    target.write_text("old")
    link = tmp_path / "l.txt"
    link.symlink_to(target)
    atomic_write(link, "new")  # a link is replaced by the file, never written through
    assert target.read_text() == "old" and link.read_text() == "new" and not link.is_symlink()


def test_a_stray_image_number_is_refused_not_read_as_a_huge_take(tmp_path):
    d = tmp_path / "c0"
    d.mkdir()
    for n in ("000000.png", "000001.png", "000003.png"):  # a dropped frame is fine
        (d / n).write_bytes(b"")
    assert list(scan_image_folder(d)) == [0, 1, 3]
    (d / "IMG_20241225_081500.png").write_bytes(b"")
    with pytest.raises(ValueError, match="IMG_20241225_081500.png lies far from the others"):
        scan_image_folder(d)


def test_a_foreign_rig_s_camera_names_never_reach_a_writer(tmp_path):
    from calib.formats import read_rig_any, write_rig_any

    with pytest.raises(ValueError, match=r"camera name '\.\./evil' is not a plain camera name"):
        write_rig_any(_rig("../evil"), tmp_path / "ocv", "opencv")
    assert not list(tmp_path.rglob("*.yml"))
    folder = tmp_path / "ocv"
    write_rig_any(_rig("c0"), folder, "opencv")  # one c0.yml
    p = folder / "c0.yml"
    p.write_text(p.read_text().replace("camera_name: c0", 'camera_name: "../evil"'))
    with pytest.raises(ValueError, match=r"ocv: camera name '\.\./evil'"):
        read_rig_any(folder)


def test_reconstruction_output_checks(tmp_path):
    from studiocap.run_state import abandon_run, begin_run, check_beside_output, check_output_folder

    take = tmp_path / "take"
    take.mkdir()
    out = tmp_path / "out"
    check_output_folder(out, inputs={"take": take})  # new: fine
    (out / "meshes").mkdir(parents=True)
    (out / "meshes" / "mine.ply").write_text("someone's mesh")
    with pytest.raises(ValueError, match="holds meshes of no studiocap run"):
        check_output_folder(out, inputs={"take": take})
    with pytest.raises(ValueError, match="lies inside the take"):
        check_output_folder(take / "rec", inputs={"take": take})
    linked = tmp_path / "linked"
    linked.mkdir()
    (linked / "meshes").symlink_to(out / "meshes", target_is_directory=True)
    with pytest.raises(ValueError, match="meshes: is a symbolic link"):
        check_output_folder(linked, inputs={"take": take})
    # a run refused mid-way is marked failed, not left for --resume to find
    run = tmp_path / "run"
    run.mkdir()
    begin_run(run, "k1", resume=False)
    abandon_run(run, "typo: no such keypoint folder")
    state = json.loads((run / ".work" / "run.json").read_text())
    assert state["state"] == "failed" and "typo" in state["reason"]
    assert begin_run(run, "k2", resume=False) is None  # the next run starts without --resume
    # a run another process began (an interruption) is not touched by this process's abandon
    (run / ".work" / "run.json").write_text(json.dumps({"state": "running", "key": "k3", "run": "elsewhere"}))
    abandon_run(run, "again")
    assert json.loads((run / ".work" / "run.json").read_text())["state"] == "running"
    # exports and evaluations go beside a reconstruction, never over what they read
    check_beside_output(run / "performance.glb", run)
    for bad in (run / "poses.json", run / "meshes" / "x.ply", run / ".work" / "e.json"):
        with pytest.raises(ValueError, match="reconstruction's"):
            check_beside_output(bad, run)
    with pytest.raises(ValueError, match="inside the truth folder"):
        check_beside_output(tmp_path / "truth" / "e.json", run, truth_folder=tmp_path / "truth")


def test_renders_never_go_into_the_take_or_over_the_meshes(tmp_path):
    from studiocap.freeview import check_render_destination

    take, out = tmp_path / "take", tmp_path / "out"
    (take / "images").mkdir(parents=True)
    (out / "meshes").mkdir(parents=True)
    assert check_render_destination(out / "renders", out, take, ["h0"]) == out / "renders"
    for bad, why in ((take / "images", "inside the take"), (out, "reconstruction folder itself"),
                     (out / "meshes", "reconstruction's meshes itself")):
        with pytest.raises(ValueError, match=why):
            check_render_destination(bad, out, take, ["h0"])


def test_demo_refuses_a_folder_of_other_files(tmp_path):
    from studiocap.demo import run_demo

    (tmp_path / "keep.txt").write_text("mine")
    with pytest.raises(ValueError, match="holds keep.txt, which is not a demo's"):
        run_demo(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_damaged_poses_and_rig_files_are_named_not_misread(tmp_path):
    from calib.formats import read_rig_any, write_rig_any
    from toolkit.body.model import POSES_FORMAT, read_poses_json

    def poses(frames):
        p = tmp_path / "poses.json"
        p.write_text(json.dumps({"format": POSES_FORMAT, "params": ["a", "b"], "joints": ["j"], "frames": frames}))
        return p

    ok = {"frame": 0, "values": [0.0, 1.0], "positions": [[0.0, 0.0, 1.0]]}
    assert len(read_poses_json(poses([ok]))["frames"]) == 1
    for frames, why in (([ok, ok], "frame 0 is listed twice"), ([{**ok, "frame": "0"}], "'frame' must be a whole"),
                        ([{**ok, "frame": -1}], "'frame' must be a whole"), ([{**ok, "values": [0.0]}], "'values' must be 2"),
                        ([{**ok, "positions": [[0.0, 1.0]]}], "'positions' must be 1 x 3")):
        with pytest.raises(ValueError, match=f"poses.json: .*{why}"):
            read_poses_json(poses(frames))
    folder = tmp_path / "em"
    write_rig_any(_rig("c0"), folder, "easymocap")
    (folder / "extri.yml").write_text("")  # truncated to nothing
    with pytest.raises(ValueError, match="extri.yml: not an OpenCV FileStorage file"):
        read_rig_any(folder)


def test_ingest_checks_its_options_before_writing_and_rig_folders_stay_one_rig(tmp_path):
    import cv2

    from calib.formats import write_rig_any
    from ingest.importer import FootageError, import_footage

    src = tmp_path / "footage"
    (src / "c0").mkdir(parents=True)
    (src / "background").mkdir()
    img = np.full((240, 320, 3), 90, np.uint8)
    for i in range(3):
        cv2.imwrite(str(src / "c0" / f"{i:06d}.png"), img)
    cv2.imwrite(str(src / "background" / "c0.png"), img)
    for kw, why in (({"background_options": {"noise_sigma": -1.0}}, "noise_sigma must be >= 0"),
                    ({"init_frames": [5]}, r"init_frames \[5\]: the take will have 3 frames")):
        with pytest.raises(FootageError, match=why):
            import_footage(src, _rig(), tmp_path / "take", **kw)
        assert not (tmp_path / "take").exists()  # nothing written
    with pytest.raises(FootageError, match="is the footage folder itself"):
        import_footage(src, _rig(), src, overwrite=True)
    assert sorted(p.name for p in (src / "c0").iterdir()) == ["000000.png", "000001.png", "000002.png"]
    # an OpenCV folder of another rig's cameras is not mixed with this one's
    folder = tmp_path / "ocv"
    write_rig_any(_rig("c0"), folder, "opencv")
    write_rig_any(_rig("c0"), folder, "opencv")  # the same rig again: fine
    with pytest.raises(ValueError, match=r"holds camera files not of this rig \(c0.yml\)"):
        write_rig_any(_rig("c9"), folder, "opencv")



def test_keypoints_outside_the_images_are_warned_about():
    from studiocap.take_keypoints import TakeKeypoints, keypoint_warnings

    f, c = 4, 2
    uv = np.full((f, c, 13, 2), 100.0)
    uv[:, 1] = 900.0  # camera b: every keypoint beyond its 256 px image
    kps = TakeKeypoints(camera_names=("a", "b"), frames=np.arange(f), detected_uv=uv, detected_conf=np.ones((f, c, 13)),
                        uv=uv, conf=np.ones((f, c, 13)), points=np.zeros((f, 13, 3)), point_conf=np.ones((f, 13)),
                        reprojection_px=np.ones((f, c)), swapped=np.zeros((f, c), bool), outlier_fraction=np.zeros(c))
    said = keypoint_warnings(kps, sizes={"a": (256, 256), "b": (256, 256)})
    assert said == ["camera b: 100 % of its keypoints lie outside its 256x256 image: keypoints of another take or "
                    "another image size?"]
    assert keypoint_warnings(kps) == []  # without the image sizes nothing is said


def test_reconstruct_says_which_camera_lacks_images(tmp_path):
    import shutil

    from studiocap.reconstruct import FitConfig, reconstruct_take
    from studiocap.simulate.session import simulate_session

    s = simulate_session(tmp_path / "s", actor="template", n_frames=2, size=(96, 96), calibration_frames=0,
                         init_frames=1, resolution=16)
    take = tmp_path / "take"
    shutil.copytree(s.take, take)
    (take / "images" / "c3" / "000001.png").unlink()
    cfg = FitConfig(resolution=16, k=1, stc_iterations=1, skeleton_iterations=1, fit_px=96)
    res = reconstruct_take(take, tmp_path / "out", refine=False, config=cfg, keypoints=False)
    said = json.loads((tmp_path / "out" / "report.json").read_text())["warnings"]
    assert "camera c3 has no image in 1 of the 2 frames (1): the fit uses the other cameras there" in said
    assert res is not None


def test_small_misreads_are_refused(tmp_path, capsys):
    from calib.formats import read_rig_any
    from ingest.importer import parse_frame_offsets
    from studiocap.cli import main

    with pytest.raises(ValueError, match="name camera 'c0' twice"):
        parse_frame_offsets("c0=1,c0=2")
    K = [[300.0, 0, 160.0], [0, 300.0, 120.0], [0, 0, 1]]
    with pytest.raises(ValueError, match="size must be"):
        Camera("c0", size=(True, True), K=K)  # TOML's size = [true, true] is not 1 x 1
    with pytest.raises(ValueError, match="camera 'c0'"):
        Camera("c0", size=(999_999, 240), K=K)
    cal = tmp_path / "camera_array.toml"
    cal.write_text('[cam_0]\nport = 0\nignore = "false"\nsize = [320, 240]\n')
    with pytest.raises(ValueError, match=r"\[cam_0\] ignore must be true or false"):
        read_rig_any(cal)
    fifo = tmp_path / "rig.toml"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="not a regular file"):
        read_rig_any(fifo)
    assert main(["export", str(tmp_path / "nowhere"), "--format", "bvh", "--out", str(tmp_path / "a.glb")]) == 2
    assert "the suffix '.glb' names glb, not --format bvh" in capsys.readouterr().err


def test_an_even_sparse_numbering_is_footage_a_lone_far_number_is_not(tmp_path):
    d = tmp_path / "c0"
    d.mkdir()
    for n in range(0, 1000, 100):  # every 100th frame kept: fine
        (d / f"frame{n:06d}.png").write_bytes(b"")
    assert len(scan_image_folder(d)) == 10
    (d / "frame099999999999.png").write_bytes(b"")
    with pytest.raises(ValueError, match="frame099999999999.png lies far from the others"):
        scan_image_folder(d)


def test_a_board_in_millimetres_and_simulate_s_clamps_are_refused(tmp_path, capsys):
    from calib.boards import Board
    from studiocap.cli import main

    with pytest.raises(ValueError, match="millimetres given"):
        Board(type="chessboard", squares_x=9, squares_y=7, square_length_m=25.0)
    assert main(["simulate", "--out", str(tmp_path / "s"), "--frames", "2", "--hidden-cameras", "5"]) == 2
    assert "--hidden-cameras must lie in [0, 4]" in capsys.readouterr().err
    assert main(["simulate", "--out", str(tmp_path / "s"), "--frames", "2", "--init-frames", "10"]) == 2
    assert "--init-frames must lie in [0, --frames 2]" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_a_file_where_an_output_folder_must_be_is_said_so_not_as_errno(tmp_path, capsys):
    from studiocap.cli import main
    from studiocap.simulate.rig import studio_rig
    from toolkit.rig_file import write_rig
    from toolkit.fileio import explain_os_error, file_in_the_way

    afile = tmp_path / "afile"
    afile.write_text("x")
    assert file_in_the_way(afile / "a" / "b") == afile and file_in_the_way(tmp_path / "new" / "b") is None
    for make, said in [(lambda: (afile / "sub").mkdir(parents=True, exist_ok=True),
                        f"cannot create {afile / 'sub'}: {afile} is a file, not a folder"),
                       (lambda: afile.mkdir(parents=True, exist_ok=True),
                        f"cannot create the folder {afile}: it is a file, not a folder"),
                       (lambda: open(afile / "x.json", "w"), f"cannot create {afile / 'x.json'}: {afile} is a file")]:
        with pytest.raises(OSError) as info:
            make()
        assert "Errno" in str(info.value) and explain_os_error(info.value).startswith(said)
    assert explain_os_error(PermissionError(13, "Permission denied", "x")) == "[Errno 13] Permission denied: 'x'"
    # through a command: one line, exit status 2
    write_rig(studio_rig(n_cameras=2, size=(64, 64)), tmp_path / "rig.toml")
    assert main(["rig", "convert", str(tmp_path / "rig.toml"), str(afile / "out" / "rig.toml")]) == 2
    err = capsys.readouterr().err
    assert err == f"studiocap rig: error: cannot create {afile / 'out'}: {afile} is a file, not a folder\n"


def test_a_warning_of_the_command_line_is_one_line(tmp_path, capsys):
    from studiocap.cli import main
    from studiocap.simulate.rig import studio_rig
    from toolkit.rig_file import write_rig

    rig = tmp_path / "rig.toml"
    write_rig(studio_rig(n_cameras=2, size=(64, 64)), rig)
    rig.write_text("scale = 1000\n" + rig.read_text())
    assert main(["rig", "check", str(rig)]) == 0
    err = capsys.readouterr().err
    assert err == f"studiocap rig: warning: {rig}: top-level key(s) 'scale' ignored (a rig.toml holds [metadata] and " \
                  "[cam_0] .. [cam_n] tables)\n"


@pytest.mark.parametrize("command", [["export", "OUT", "--out", "x.bvh"], ["view", "OUT", "--no-open"],
                                     ["simulate", "--out", "s", "--frames", "2"], ["ingest", "SRC", "--rig", "r.toml", "--out", "t"],
                                     ["record", "sim:1", "--out", "t", "--seconds", "0.1"]])
def test_every_fps_option_is_bounded_alike(tmp_path, capsys, monkeypatch, command):
    from studiocap.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(command + ["--fps", "1e-300"]) == 2
    err = capsys.readouterr().err
    assert err.endswith(": error: --fps must lie in [0.1, 1000] frames per second, got 1e-300\n") and err.count("\n") == 1
    assert os.listdir(tmp_path) == []  # refused before anything is read or written
