"""Calibration boards: the ``board.toml`` file, corner positions, a colour chart, the printed image.

A board is a plane with a chessboard or a ChArUco pattern (FORMATS.md ``board.toml``)
and, optionally, a colour chart printed beside the pattern (keys ``chart_*`` added to
``board.toml``) so that colour calibration (Sect. 4) sees more than black and white.

Board frame (OpenCV's): origin at the top-left outer corner of the pattern, x along
``squares_x``, y along ``squares_y`` (down the printed page), z into the board (away
from someone looking at the printed side); metres. Inner corner ``(i, j)`` (0-based)
is at ``((i + 1) * s, (j + 1) * s, 0)`` with ``s = square_length_m``; its id is
``j * (squares_x - 1) + i``, for ChArUco as in ``cv2.aruco.CharucoBoard`` and for a
chessboard in the row-major order of ``cv2.findChessboardCorners``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import cv2
import numpy as np

from toolkit.checks import check_array, check_choice, check_finite_number, check_int, check_nonnegative, check_positive
from toolkit.fileio import check_format_tag, read_toml, write_toml

__all__ = [
    "BOARD_FORMAT",
    "COLORCHECKER24_SRGB",
    "INK_RGB",
    "PAPER_RGB",
    "Board",
    "BoardFileError",
    "BoardTexture",
    "ColorChart",
    "board_texture",
    "read_board",
    "write_board",
]

BOARD_FORMAT = "studiocap-board/1"

#: sRGB values (0..255) of the 24 patches of the classic colour checker, row by row
#: (BabelColor's published averages, rounded).
COLORCHECKER24_SRGB = np.array(
    [
        [115, 82, 68], [194, 150, 130], [98, 122, 157], [87, 108, 67], [133, 128, 177], [103, 189, 170],
        [214, 126, 44], [80, 91, 166], [193, 90, 99], [94, 60, 108], [157, 188, 64], [224, 163, 46],
        [56, 61, 150], [70, 148, 73], [175, 54, 60], [231, 199, 31], [187, 86, 149], [8, 133, 161],
        [243, 243, 242], [200, 200, 200], [160, 160, 160], [122, 122, 121], [85, 85, 85], [52, 52, 52],
    ],
    dtype=np.uint8,
)

#: Rendered albedo of the printed board as seen under the studio light: paper and ink
#: are not 255 and 0, which keeps simulated cameras with gains > 1 out of saturation.
PAPER_RGB = 205.0
INK_RGB = 30.0


#: Largest square of a calibration board [m] (a board given in millimetres is refused).
MAX_SQUARE_M = 1.0
#: Smallest square and marker of a calibration board [m] (a board given in kilometres, or a
#: scale that makes the markers vanish, is refused).
MIN_SQUARE_M = 1e-3

class BoardFileError(ValueError):
    """A ``board.toml`` that cannot be read: the message names the file and the problem."""


@dataclass(frozen=True, eq=False)
class ColorChart:
    """A grid of coloured patches printed on the board plane.

    Parameters
    ----------
    origin_m : (2,) float
        Board-frame position of the chart's top-left corner [m].
    patch_m : float
        Side of one square patch [m].
    gap_m : float
        Space between neighbouring patches [m].
    columns, rows : int
        Patches along board x and board y; patch ``r * columns + c`` has colour
        ``colors[r * columns + c]``.
    colors : (columns * rows, 3) uint8
        sRGB of each patch (default: the 24 patches of the classic colour checker).
    """

    origin_m: tuple[float, float]
    patch_m: float
    gap_m: float = 0.0
    columns: int = 6
    rows: int = 4
    colors: np.ndarray = field(default_factory=lambda: COLORCHECKER24_SRGB.copy())

    def __post_init__(self) -> None:
        check_positive(self.patch_m, name="chart patch_m")
        if not check_nonnegative(self.gap_m, name="chart gap_m") >= 0:
            raise ValueError(f"chart gap_m must be >= 0, got {self.gap_m}")
        check_int(self.columns, name="chart columns", minimum=1)
        check_int(self.rows, name="chart rows", minimum=1)
        colors = np.asarray(self.colors)
        if colors.shape != (self.columns * self.rows, 3):
            raise ValueError(f"chart colors must have shape ({self.columns * self.rows}, 3), got {colors.shape}")
        object.__setattr__(self, "colors", colors.astype(np.uint8))
        origin = check_array(self.origin_m, name="chart origin_m", shape=(2,))
        object.__setattr__(self, "origin_m", (float(origin[0]), float(origin[1])))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ColorChart):
            return NotImplemented
        return (self.origin_m, self.patch_m, self.gap_m, self.columns, self.rows) == (
            other.origin_m, other.patch_m, other.gap_m, other.columns, other.rows
        ) and np.array_equal(self.colors, other.colors)

    def __hash__(self) -> int:
        return hash((self.origin_m, self.patch_m, self.gap_m, self.columns, self.rows))

    @property
    def n_patches(self) -> int:
        return self.columns * self.rows

    def patch_centres(self) -> np.ndarray:
        """Board-frame centres of the patches, ``(n_patches, 3)`` [m] (z = 0)."""
        c, r = np.meshgrid(np.arange(self.columns), np.arange(self.rows))
        step = self.patch_m + self.gap_m
        x = self.origin_m[0] + c.ravel() * step + self.patch_m / 2
        y = self.origin_m[1] + r.ravel() * step + self.patch_m / 2
        return np.stack([x, y, np.zeros_like(x)], axis=1)

    @property
    def extent_m(self) -> tuple[float, float]:
        """Width and height of the whole chart [m]."""
        step = self.patch_m + self.gap_m
        return self.columns * step - self.gap_m, self.rows * step - self.gap_m


@dataclass(frozen=True)
class Board:
    """A calibration board (FORMATS.md ``board.toml``).

    Parameters
    ----------
    type : {'charuco', 'chessboard'}
    squares_x, squares_y : int
        Squares along board x and y (>= 3 and >= 2; a chessboard has
        ``(squares_x - 1) x (squares_y - 1)`` inner corners).
    square_length_m : float
        Side of one square [m].
    marker_length_m : float or None
        Side of an ArUco marker [m] (ChArUco only, < ``square_length_m``).
    dictionary : str
        OpenCV predefined dictionary name (ChArUco only), e.g. ``"DICT_5X5_100"``.
    chart : ColorChart or None
        A colour chart printed on the same plane, if any.
    """

    type: str
    squares_x: int
    squares_y: int
    square_length_m: float
    marker_length_m: float | None = None
    dictionary: str = "DICT_5X5_100"
    chart: ColorChart | None = None

    def __post_init__(self) -> None:
        check_choice(self.type, ("charuco", "chessboard"), name="type")
        check_int(self.squares_x, name="squares_x", minimum=3)
        check_int(self.squares_y, name="squares_y", minimum=3 if self.type == "chessboard" else 2)
        check_positive(self.square_length_m, name="square_length_m")
        if self.square_length_m > MAX_SQUARE_M:  # a board's lengths in millimetres, say
            raise ValueError(f"square_length_m is in metres: {self.square_length_m:g} m squares are no calibration "
                             f"board (at most {MAX_SQUARE_M:g} m; millimetres given?)")
        if self.square_length_m < MIN_SQUARE_M:
            raise ValueError(f"square_length_m is in metres: {self.square_length_m:g} m squares are no calibration "
                             f"board (at least {MIN_SQUARE_M:g} m)")
        if self.type == "charuco":
            if self.marker_length_m is None:
                raise ValueError("marker_length_m is required for a charuco board")
            m = check_positive(self.marker_length_m, name="marker_length_m")
            if m < MIN_SQUARE_M:
                raise ValueError(f"marker_length_m must be at least {MIN_SQUARE_M:g} m, got {m:g}")
            if m >= self.square_length_m:
                raise ValueError(
                    f"marker_length_m must be < square_length_m ({self.square_length_m}), got {self.marker_length_m}"
                )
            if (not isinstance(self.dictionary, str) or not self.dictionary.startswith("DICT_")
                    or not hasattr(cv2.aruco, self.dictionary)):
                raise ValueError(f"dictionary must be an OpenCV predefined dictionary name like 'DICT_5X5_100', got {self.dictionary!r}")
            n_markers = (self.squares_x * self.squares_y) // 2
            if n_markers > self.aruco_dictionary().bytesList.shape[0]:
                raise ValueError(f"dictionary {self.dictionary} has fewer markers than the board needs ({n_markers})")

    # -- geometry ---------------------------------------------------------------
    @property
    def n_corners(self) -> int:
        """Number of inner corners (ids ``0 .. n_corners - 1``)."""
        return (self.squares_x - 1) * (self.squares_y - 1)

    @property
    def symmetric(self) -> bool:
        """A chessboard of odd x odd squares: the same pattern after half a turn (corner numbering ambiguous)."""
        return self.type == "chessboard" and self.squares_x % 2 == 1 and self.squares_y % 2 == 1

    @property
    def pattern_size(self) -> tuple[int, int]:
        """Inner corners ``(columns, rows)``, as ``cv2.findChessboardCorners`` takes them."""
        return self.squares_x - 1, self.squares_y - 1

    def corner_points(self) -> np.ndarray:
        """Board-frame positions of all inner corners by id, ``(n_corners, 3)`` [m]."""
        i, j = np.meshgrid(np.arange(self.squares_x - 1), np.arange(self.squares_y - 1))
        s = self.square_length_m
        return np.stack([(i.ravel() + 1) * s, (j.ravel() + 1) * s, np.zeros(i.size)], axis=1)

    @property
    def extent_m(self) -> tuple[float, float]:
        """Width and height of the pattern [m]."""
        return self.squares_x * self.square_length_m, self.squares_y * self.square_length_m

    def square_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Board-frame centres of the plain (marker-free) black squares and of the white squares.

        Returns ``(black (k, 3), white (m, 3))`` [m]. For ChArUco the white squares carry
        markers, so only the corners of a white square outside its marker are plain; the
        centres returned for white squares are then the midpoints between marker edge and
        square edge (left side), still paper white.
        """
        s = self.square_length_m
        i, j = np.meshgrid(np.arange(self.squares_x), np.arange(self.squares_y))
        i, j = i.ravel(), j.ravel()
        black = self._is_black(i, j)
        cx, cy = (i + 0.5) * s, (j + 0.5) * s
        pts_b = np.stack([cx[black], cy[black], np.zeros(black.sum())], axis=1)
        wx = cx[~black]
        if self.type == "charuco":
            margin = (s - float(self.marker_length_m)) / 2
            wx = i[~black] * s + margin / 2
        pts_w = np.stack([wx, cy[~black], np.zeros((~black).sum())], axis=1)
        return pts_b, pts_w

    def _is_black(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        if self.type == "chessboard":
            return (i + j) % 2 == 0
        # Which ChArUco squares are black depends on OpenCV's layout rules (legacy or
        # not, parity of squares_y): read it off the generated image, at a pixel near a
        # square's corner, which a marker never covers.
        p = 64
        img = self.pattern_image(px_per_square=p)
        return img[j * p + 1, i * p + 1] < 128

    # -- OpenCV objects ---------------------------------------------------------
    def aruco_dictionary(self) -> Any:
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def charuco_board(self) -> Any:
        """The ``cv2.aruco.CharucoBoard`` of this board (ChArUco only)."""
        if self.type != "charuco":
            raise ValueError(f"board type is {self.type!r}, not 'charuco'")
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square_length_m, float(self.marker_length_m), self.aruco_dictionary()
        )

    def pattern_image(self, *, px_per_square: int = 64) -> np.ndarray:
        """The printed pattern, ``(squares_y * p, squares_x * p)`` uint8 (0 black, 255 white).

        ChArUco through ``CharucoBoard.generateImage``; a chessboard drawn here (top-left
        square black).
        """
        p = check_int(px_per_square, name="px_per_square", minimum=4)
        w, h = self.squares_x * p, self.squares_y * p
        if self.type == "charuco":
            return self.charuco_board().generateImage((w, h), marginSize=0, borderBits=1)
        i, j = np.meshgrid(np.arange(self.squares_x), np.arange(self.squares_y))
        cells = np.where((i + j) % 2 == 0, 0, 255).astype(np.uint8)
        return np.kron(cells, np.ones((p, p), dtype=np.uint8))


class BoardTexture(NamedTuple):
    """The whole printed card as an image, for rendering.

    ``image`` is ``(H, W, 4)`` uint8 RGBA (alpha 255 on the card); texture pixel
    ``(u, v)`` has its centre at board point
    ``(origin_m[0] + (u + 0.5) / px_per_m, origin_m[1] + (v + 0.5) / px_per_m)``.
    """

    image: np.ndarray
    origin_m: tuple[float, float]
    px_per_m: float


def board_texture(board: Board, *, px_per_square: int = 48, margin_squares: float = 0.5) -> BoardTexture:
    """Render the printed card: pattern, colour chart and a white margin, as RGBA.

    Values are the board's albedo under the studio light: paper ``PAPER_RGB``, ink
    ``INK_RGB``, and chart patches mapped the same way (``INK + (PAPER - INK) * srgb / 255``).
    """
    if not isinstance(board, Board):
        raise TypeError(f"board must be a Board, got {type(board).__name__}")
    p = check_int(px_per_square, name="px_per_square", minimum=4)
    ppm = p / board.square_length_m
    pw, ph = board.extent_m
    x0, y0, x1, y1 = 0.0, 0.0, pw, ph
    if board.chart is not None:
        cw, ch = board.chart.extent_m
        ox, oy = board.chart.origin_m
        x0, y0, x1, y1 = min(x0, ox), min(y0, oy), max(x1, ox + cw), max(y1, oy + ch)
    m = margin_squares * board.square_length_m
    # Snap the card's origin to whole texture pixels so the pattern lands on pixel edges.
    ox_px = int(np.ceil((m - x0) * ppm))
    oy_px = int(np.ceil((m - y0) * ppm))
    W = int(np.ceil((x1 + m) * ppm)) + ox_px
    H = int(np.ceil((y1 + m) * ppm)) + oy_px
    gray = np.full((H, W), 255, dtype=np.uint8)
    pat = board.pattern_image(px_per_square=p)
    gray[oy_px : oy_px + pat.shape[0], ox_px : ox_px + pat.shape[1]] = pat
    rgb = np.repeat(gray[:, :, None], 3, axis=2)
    if board.chart is not None:
        ch = board.chart
        step = ch.patch_m + ch.gap_m
        for k in range(ch.n_patches):
            r, c = divmod(k, ch.columns)
            u0 = ox_px + int(round((ch.origin_m[0] + c * step) * ppm))
            v0 = oy_px + int(round((ch.origin_m[1] + r * step) * ppm))
            n = int(round(ch.patch_m * ppm))
            rgb[v0 : v0 + n, u0 : u0 + n] = ch.colors[k]
    albedo = INK_RGB + (PAPER_RGB - INK_RGB) * rgb.astype(np.float32) / 255.0
    out = np.empty((H, W, 4), dtype=np.uint8)
    out[:, :, :3] = np.clip(albedo + 0.5, 0, 255).astype(np.uint8)
    out[:, :, 3] = 255
    return BoardTexture(image=out, origin_m=(-ox_px / ppm, -oy_px / ppm), px_per_m=float(ppm))


# -- board.toml ---------------------------------------------------------------------

def read_board(path: str | os.PathLike) -> Board:
    """Read a ``board.toml`` (FORMATS.md), with the optional ``chart_*`` keys, or caliscope's
    ``charuco.toml`` (recognized by its ``columns``, ``rows`` and ``aruco_scale`` keys).

    Raises
    ------
    BoardFileError
        Naming the file and the problem (missing file, bad TOML, unknown format,
        missing or bad keys).
    """
    path = os.fspath(path)
    data = read_toml(path, missing="no such board file", error=BoardFileError)
    if "format" not in data and {"columns", "rows", "aruco_scale"} <= set(data):
        return _caliscope_board(data, path)
    check_format_tag(data.get("format"), BOARD_FORMAT, path=path, error=BoardFileError)
    for key in ("type", "squares_x", "squares_y", "square_length_m"):
        if key not in data:
            raise BoardFileError(f"{path}: lacks the key {key!r}")
    try:
        chart = None
        if "chart" in data:
            if data["chart"] != "colorchecker24":
                raise ValueError(f"chart must be 'colorchecker24', got {data['chart']!r}")
            chart = ColorChart(
                origin_m=tuple(data["chart_origin_m"]),
                patch_m=float(data["chart_patch_m"]),
                gap_m=float(data.get("chart_gap_m", 0.0)),
                columns=int(data.get("chart_columns", 6)),
                rows=int(data.get("chart_rows", 4)),
            )
        return Board(
            type=data["type"],
            squares_x=data["squares_x"],
            squares_y=data["squares_y"],
            square_length_m=data["square_length_m"],
            marker_length_m=data.get("marker_length_m"),
            dictionary=data.get("dictionary", "DICT_5X5_100"),
            chart=chart,
        )
    except KeyError as exc:
        raise BoardFileError(f"{path}: lacks the key {exc.args[0]!r}") from None
    except (ValueError, TypeError) as exc:
        raise BoardFileError(f"{path}: {exc}") from None


#: caliscope's board units, in metres.
_CALISCOPE_UNITS_M = {"inch": 0.0254, "cm": 0.01}


def _caliscope_board(data: dict, path: str) -> Board:
    """A ChArUco :class:`Board` from caliscope's ``charuco.toml``, read as caliscope's
    ``Charuco.board`` builds its OpenCV board: the square is the measured
    ``square_size_override_cm`` where given (older files spell it ``overide``), else the
    largest square the sheet holds, ``min(board_height / rows, board_width / columns)`` in
    ``units`` (``inch`` or ``cm``); the marker is ``aruco_scale`` of the square. An inverted
    print needs nothing more (the detector tries both polarities). caliscope's
    ``legacy_pattern`` (OpenCV's pre-4.6 layout) matters only for an even number of rows,
    which studiocap does not draw: refused there."""
    try:
        cols = check_int(data["columns"], name="columns", minimum=3)
        rows = check_int(data["rows"], name="rows", minimum=2)
        for key in ("inverted", "legacy_pattern"):
            if key in data and not isinstance(data[key], bool):
                raise ValueError(f"{key} must be true or false, got {data[key]!r}")
        unit = data.get("units", "inch")
        if unit not in _CALISCOPE_UNITS_M:
            raise ValueError(f"units must be one of {sorted(_CALISCOPE_UNITS_M)}, got {unit!r}")
        override = data.get("square_size_override_cm", data.get("square_size_overide_cm"))
        measured = None if override is None else check_finite_number(override, name="square_size_override_cm",
                                                                      minimum=0.0)
        if measured:  # 0, as in caliscope's own `if override:`, is "not measured"
            square = measured / 100
        else:
            u = _CALISCOPE_UNITS_M[unit]
            height = check_finite_number(data["board_height"], name="board_height", minimum=0.0)
            width = check_finite_number(data["board_width"], name="board_width", minimum=0.0)
            square = min(height * u / rows, width * u / cols)
        scale = check_finite_number(data["aruco_scale"], name="aruco_scale", minimum=0.0)
        if not 0.0 < scale < 1.0:
            raise ValueError(f"aruco_scale must lie between 0 and 1 (the marker's share of its square), got {scale:g}")
        if data.get("legacy_pattern") and rows % 2 == 0:
            raise ValueError("legacy_pattern = true with an even number of rows (OpenCV's pre-4.6 ChArUco layout) "
                             "is not supported")
        dictionary = data.get("dictionary", "DICT_4X4_50")
        if not isinstance(dictionary, str):
            raise ValueError(f"dictionary must be an OpenCV dictionary name, got {dictionary!r}")
        return Board(type="charuco", squares_x=cols, squares_y=rows, square_length_m=square,
                     marker_length_m=square * scale, dictionary=dictionary)
    except KeyError as exc:
        raise BoardFileError(f"{path}: caliscope charuco.toml lacks the key {exc.args[0]!r}") from None
    except (ValueError, TypeError) as exc:
        raise BoardFileError(f"{path}: caliscope charuco.toml: {exc}") from None


def write_board(board: Board, path: str | os.PathLike) -> None:
    """Write ``board`` as ``board.toml`` (atomically); a chart is written as ``chart_*`` keys."""
    if not isinstance(board, Board):
        raise TypeError(f"board must be a Board, got {type(board).__name__}")
    doc: dict[str, Any] = {
        "format": BOARD_FORMAT,
        "type": board.type,
        "squares_x": int(board.squares_x),
        "squares_y": int(board.squares_y),
        "square_length_m": float(board.square_length_m),
    }
    if board.type == "charuco":
        doc["marker_length_m"] = float(board.marker_length_m)  # type: ignore[arg-type]
        doc["dictionary"] = board.dictionary
    if board.chart is not None:
        if not np.array_equal(board.chart.colors, COLORCHECKER24_SRGB):
            raise ValueError("only the colorchecker24 chart can be written to board.toml")
        doc.update(
            chart="colorchecker24",
            chart_origin_m=[float(v) for v in board.chart.origin_m],
            chart_patch_m=float(board.chart.patch_m),
            chart_gap_m=float(board.chart.gap_m),
            chart_columns=int(board.chart.columns),
            chart_rows=int(board.chart.rows),
        )
    write_toml(path, doc)
