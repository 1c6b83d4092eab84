"""Rig calibration through OpenCV: boards, intrinsics, extrinsics in one world frame, colour.

Modules, in the order a calibration runs:

- :mod:`calib.boards` — ``board.toml``, corner geometry, the printed card and colour chart;
- :mod:`calib.detect` — chessboard / ChArUco corners (inverted prints included), per camera in threads;
- :mod:`calib.intrinsics` — ``cv2.calibrateCamera`` per camera, outlier views dropped, or locked intrinsics;
- :mod:`calib.intrinsics_model` — view checks and the camera model each camera's views support (held-out error);
- :mod:`calib.extrinsics` — the names of the three extrinsic steps: :mod:`calib.overlap` (overlap matrix,
  spanning tree), :mod:`calib.initial_poses`, :mod:`calib.bundle_adjustment` (robust, per-camera free intrinsics
  and priors);
- :mod:`calib.points` — poses from hand-clicked points of known 3D points (``calibrate --points``);
- :mod:`calib.world` — the world frame (+Z up, metres, floor at z = 0);
- :mod:`calib.solve` — :func:`calib.solve.calibrate_rig`, the steps above in one call;
- :mod:`calib.color` — 3x4 affine colour transforms into the reference camera's colours (Sect. 4);
- :mod:`calib.pipeline` — a folder of footage to a rig, as ``studiocap calibrate`` does;
- :mod:`calib.report`, :mod:`calib.compare` — report, figures against a known rig;
- :mod:`calib.formats` — rig files of other tools in and out (Qualisys, caliscope, anipose,
  EasyMocap, OpenCV FileStorage): ``read_rig_any``, ``write_rig_any``, ``check_rig_axes``.

``calib`` imports ``toolkit`` only.
"""
