"""Boards: validation, corner geometry, board.toml round trip, the printed card."""

from __future__ import annotations

import numpy as np
import pytest

from calib.boards import (
    INK_RGB,
    PAPER_RGB,
    Board,
    BoardFileError,
    ColorChart,
    board_texture,
    read_board,
    write_board,
)


def charuco(**kw):
    args = dict(type="charuco", squares_x=5, squares_y=4, square_length_m=0.04, marker_length_m=0.03, dictionary="DICT_4X4_50")
    args.update(kw)
    return Board(**args)


def test_corner_points_hand_worked():
    b = Board("chessboard", 3, 3, 0.1)
    assert b.n_corners == 4 and b.pattern_size == (2, 2)
    np.testing.assert_allclose(b.corner_points(), [[0.1, 0.1, 0], [0.2, 0.1, 0], [0.1, 0.2, 0], [0.2, 0.2, 0]])


def test_charuco_corners_match_opencv():
    b = charuco()
    np.testing.assert_allclose(b.corner_points(), b.charuco_board().getChessboardCorners(), atol=1e-7)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(type="circles"), "type must be one of"),
        (dict(squares_x=2), "squares_x must be >= 3"),
        (dict(square_length_m=0.0), "square_length_m must be > 0"),
        (dict(marker_length_m=0.05), "marker_length_m must be < square_length_m"),
        (dict(marker_length_m=None), "marker_length_m is required"),
        (dict(dictionary="DICT_NOPE"), "dictionary must be an OpenCV predefined"),
        (dict(squares_x=12, squares_y=12), "fewer markers than the board needs"),
    ],
)
def test_bad_board(kw, match):
    with pytest.raises(ValueError, match=match):
        charuco(**kw)


def test_square_centres_color_and_count():
    for b in (charuco(), Board("chessboard", 5, 4, 0.04)):
        black, white = b.square_centres()
        assert len(black) + len(white) == b.squares_x * b.squares_y
        p = 40
        img = b.pattern_image(px_per_square=p)
        ppm = p / b.square_length_m
        for pts, dark in ((black, True), (white, False)):
            u = np.floor(pts[:, 0] * ppm).astype(int)
            v = np.floor(pts[:, 1] * ppm).astype(int)
            assert np.all((img[v, u] < 128) == dark)


def test_chart_patch_centres_hand_worked():
    ch = ColorChart(origin_m=(0.0, 1.0), patch_m=0.1, gap_m=0.02, columns=12, rows=2)
    c = ch.patch_centres()
    np.testing.assert_allclose(c[0], [0.05, 1.05, 0])
    np.testing.assert_allclose(c[1], [0.17, 1.05, 0])
    np.testing.assert_allclose(c[12], [0.05, 1.17, 0])
    assert ch.extent_m == pytest.approx((12 * 0.12 - 0.02, 0.22))


def test_chart_bad_colors():
    with pytest.raises(ValueError, match="chart colors must have shape"):
        ColorChart(origin_m=(0, 0), patch_m=0.1, columns=5, rows=5)


def test_board_toml_round_trip(tmp_path):
    b = charuco(chart=ColorChart(origin_m=(0.0, 0.17), patch_m=0.015, gap_m=0.002, columns=12, rows=2))
    write_board(b, tmp_path / "board.toml")
    r = read_board(tmp_path / "board.toml")
    assert (r.type, r.squares_x, r.squares_y, r.square_length_m, r.marker_length_m, r.dictionary) == (
        "charuco", 5, 4, 0.04, 0.03, "DICT_4X4_50")
    assert r.chart is not None and r.chart.origin_m == (0.0, 0.17) and r.chart.columns == 12
    c = Board("chessboard", 10, 7, 0.025)
    write_board(c, tmp_path / "c.toml")
    assert read_board(tmp_path / "c.toml") == c


@pytest.mark.parametrize(
    "text, match",
    [
        ('format = "studiocap-board/2"\ntype="chessboard"', "version .* is not supported"),
        ('format = "other/1"', "not a studiocap-board"),
        ('type = "chessboard"', "lacks the key 'format'"),
        ('format = "studiocap-board/1"\ntype = "chessboard"\nsquares_x = 5\nsquares_y = 4', "lacks the key 'square_length_m'"),
        ('format = "studiocap-board/1"\ntype = "chessboard"\nsquares_x = 1\nsquares_y = 4\nsquare_length_m = 0.1', "squares_x must be >= 3"),
        ("format = [", "not valid TOML"),
    ],
)
def test_read_board_errors(tmp_path, text, match):
    p = tmp_path / "board.toml"
    p.write_text(text)
    with pytest.raises(BoardFileError, match=match):
        read_board(p)
    with pytest.raises(BoardFileError, match="no such board file"):
        read_board(tmp_path / "absent.toml")


def test_texture_maps_board_points_to_pixels():
    b = Board("chessboard", 4, 3, 0.1, chart=None)
    t = board_texture(b, px_per_square=20, margin_squares=0.5)
    assert t.image.shape[2] == 4 and np.all(t.image[:, :, 3] == 255)

    def at(x, y):
        u = int(round((x - t.origin_m[0]) * t.px_per_m - 0.5))
        v = int(round((y - t.origin_m[1]) * t.px_per_m - 0.5))
        return t.image[v, u, :3]

    assert np.all(at(0.05, 0.05) == round(INK_RGB))  # top-left square is black
    assert np.all(at(0.15, 0.05) == round(PAPER_RGB))
    assert np.all(at(-0.03, 0.05) == round(PAPER_RGB))  # the white margin
    with pytest.raises(TypeError, match="board must be a Board"):
        board_texture("charuco")


def test_caliscope_charuco_toml_is_read_as_caliscope_builds_its_board(tmp_path):
    from calib.boards import BoardFileError, read_board

    p = tmp_path / "charuco.toml"
    p.write_text('columns = 4\nrows = 5\nboard_height = 11.0\nboard_width = 8.5\ndictionary = "DICT_4X4_1000"\n'
                 'units = "inch"\naruco_scale = 0.75\nsquare_size_override_cm = 5.4\ninverted = true\n'
                 'legacy_pattern = false\n')
    b = read_board(p)
    assert (b.type, b.squares_x, b.squares_y, b.dictionary) == ("charuco", 4, 5, "DICT_4X4_1000")
    assert b.square_length_m == pytest.approx(0.054) and b.marker_length_m == pytest.approx(0.0405)
    # no measured square: the largest the sheet holds, min(11 in / 5, 8.5 in / 4)
    p.write_text(p.read_text().replace("square_size_override_cm = 5.4\n", ""))
    assert read_board(p).square_length_m == pytest.approx(8.5 * 0.0254 / 4)
    p.write_text(p.read_text().replace("rows = 5", "rows = 6").replace("legacy_pattern = false", "legacy_pattern = true"))
    with pytest.raises(BoardFileError, match=r"charuco.toml: caliscope charuco.toml: legacy_pattern"):
        read_board(p)
    p.write_text("columns = 4\naruco_scale = 0.75\nrows = 5\n")
    with pytest.raises(BoardFileError, match="lacks the key 'board_height'"):
        read_board(p)


_CHARUCO = ('columns = 4\nrows = 5\nboard_height = 11.0\nboard_width = 8.5\ndictionary = "DICT_4X4_1000"\n'
            'units = "inch"\naruco_scale = 0.75\nsquare_size_override_cm = 5.4\ninverted = true\nlegacy_pattern = false\n')


@pytest.mark.parametrize("old, new, match", [
    ("columns = 4", "columns = 4.5", "columns must be an integer"),
    ("rows = 5", "rows = true", "rows must be an integer"),
    ("aruco_scale = 0.75", "aruco_scale = 1e-300", "marker_length_m must be at least 0.001 m"),
    ("aruco_scale = 0.75", "aruco_scale = 1.5", "aruco_scale must lie between 0 and 1"),
    ("square_size_override_cm = 5.4", "square_size_override_cm = 1e-300", r"square_length_m is in metres: .* \(at least 0.001 m\)"),
    ("square_size_override_cm = 5.4", "square_size_override_cm = true", "square_size_override_cm must be a number"),
    ("square_size_override_cm = 5.4", "square_size_override_cm = -5.4", "square_size_override_cm must be >= 0"),
    ("inverted = true", 'inverted = "x"', "inverted must be true or false"),
    ('units = "inch"', 'units = "mm"', "units must be one of"),
])
def test_caliscope_charuco_toml_values_are_checked_not_cast(tmp_path, old, new, match):
    # found by fuzzing: columns 4.5 was read as 4, a scale of 1e-300 gave markers of 5e-302 m
    from calib.boards import BoardFileError, read_board

    p = tmp_path / "charuco.toml"
    p.write_text(_CHARUCO.replace(old, new))
    with pytest.raises(BoardFileError, match=f"charuco.toml: caliscope charuco.toml: {match}"):
        read_board(p)
