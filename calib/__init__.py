"""Rig calibration through OpenCV: boards, intrinsics, extrinsics in one world frame, colour."""
