"""The HTML report of a reconstruction: pictures where a person would rather look than read.

A :class:`Report` collects headings, paragraphs, tables and PNG figures and writes one
self-contained folder (``report.html`` beside its ``figures/``). The picture helpers
here draw what the other layers do not: the rig seen from above and from the side,
and the table of timings beside the paper's 2005 figures.

:func:`write_fit_report` is ``reconstruct --overlays``'s ``OUT/report.html``: what the
fit used, its warnings, per camera the mean IoU and the distance of the model's joints
to the 2D keypoints, and per camera the pictures of a few frames (the silhouette
overlay; with keypoints the 2D and the reprojected 3D keypoints, issue 14).
"""

from __future__ import annotations

import html
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Report", "write_png", "plot_rig", "PAPER_TIMINGS_S"]

#: The paper's runtimes (Sect. 8; Pentium 4 + GeForce 6800, 2005) [s].
PAPER_TIMINGS_S = {
    "skeleton adaptation, per iteration": 60.0,
    "spatio-temporal FFD, K = 5": 15 * 60.0,
    "dynamic refinement, per frame": 4 * 60.0,
}


def write_png(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write an RGB ``(h, w, 3)`` or grey ``(h, w)`` uint8 image as PNG; returns the path."""
    import cv2

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img = np.asarray(image)
    if img.dtype == bool:
        img = img.astype(np.uint8) * 255
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"{path}: could not write PNG")
    return path


def plot_rig(rig: Any, path: str | os.PathLike, *, area_m: float = 4.0, title: str = "") -> Path:
    """Draw the rig from above and from the side (camera centres, viewing directions,
    the capture area) with matplotlib; returns the PNG path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    h = area_m / 2
    for ax, (i, j, xl, yl) in zip(axes, ((0, 1, "x [m]", "y [m]"), (0, 2, "x [m]", "z [m]"))):
        if j == 1:
            ax.add_patch(plt.Rectangle((-h, -h), area_m, area_m, fill=False, ls="--", color="0.5"))
        else:
            ax.axhline(0, color="0.5", lw=1)
        for cam in rig:
            c, d = cam.centre, cam.forward
            ax.plot(c[i], c[j], "o", color="tab:blue")
            ax.annotate("", xy=(c[i] + 0.9 * d[i], c[j] + 0.9 * d[j]), xytext=(c[i], c[j]),
                        arrowprops=dict(arrowstyle="->", color="tab:blue"))
            ax.text(c[i], c[j] + 0.15, cam.name, ha="center", fontsize=8)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
    axes[0].set_title("from above")
    axes[1].set_title("from the side")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


class Report:
    """An HTML report under ``folder``: ``folder/report.html`` and ``folder/figures/``.

    Parameters
    ----------
    folder : path
        Created if missing.
    title : str
    """

    def __init__(self, folder: str | os.PathLike, *, title: str) -> None:
        self.folder = Path(folder)
        self.figures = self.folder / "figures"
        self.figures.mkdir(parents=True, exist_ok=True)
        self.title = title
        self._parts: list[str] = []

    def heading(self, text: str, *, level: int = 2) -> None:
        self._parts.append(f"<h{level}>{html.escape(text)}</h{level}>")

    def paragraph(self, text: str) -> None:
        self._parts.append(f"<p>{html.escape(text)}</p>")

    def embed(self, href: str, *, height_px: int = 480, title: str = "") -> None:
        """Another page of the report folder (``href``, relative), shown inline in a frame."""
        self._parts.append(f'<iframe src="{html.escape(href, quote=True)}" title="{html.escape(title, quote=True)}" '
                           f'style="width:100%;height:{int(height_px)}px;border:0"></iframe>')

    def link(self, href: str, text: str, *, after: str = "") -> None:
        """A paragraph holding a link to ``href`` (relative to the report), then ``after``."""
        self._parts.append(f'<p><a href="{html.escape(href, quote=True)}">{html.escape(text)}</a>'
                           f"{html.escape(after)}</p>")

    def table(self, rows: Sequence[Sequence[Any]], *, header: Sequence[str]) -> None:
        def cell(v: Any) -> str:
            if isinstance(v, float):
                return f"{v:.4g}"
            return html.escape(str(v))

        head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in r) + "</tr>" for r in rows)
        self._parts.append(f"<table><tr>{head}</tr>{body}</table>")

    def mapping(self, values: Mapping[str, Any], *, header: Sequence[str] = ("", "value")) -> None:
        self.table([(k, v) for k, v in values.items()], header=header)

    def figure(self, path: str | os.PathLike, *, caption: str = "", width: int | None = None) -> None:
        """Add a PNG that already exists (inside or outside ``figures/``)."""
        rel = os.path.relpath(Path(path), self.folder)
        w = f' width="{width}"' if width else ""
        self._parts.append(
            f'<figure><img src="{html.escape(rel)}"{w}><figcaption>{html.escape(caption)}</figcaption></figure>'
        )

    def image(self, name: str, image: np.ndarray, *, caption: str = "", width: int | None = None) -> Path:
        """Save ``image`` as ``figures/<name>.png`` and add it."""
        p = write_png(self.figures / f"{name}.png", image)
        self.figure(p, caption=caption, width=width)
        return p

    def write(self) -> Path:
        style = (
            "body{font-family:sans-serif;max-width:1200px;margin:2em auto;color:#222}"
            "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
            "th{background:#f0f0f0}figure{display:inline-block;margin:6px}img{max-width:100%}"
            "figcaption{font-size:85%;color:#555}"
        )
        doc = (
            f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(self.title)}</title>"
            f"<style>{style}</style></head><body><h1>{html.escape(self.title)}</h1>"
            + "\n".join(self._parts)
            + "</body></html>"
        )
        out = self.folder / "report.html"
        out.write_text(doc)
        return out


def write_fit_report(out: str | os.PathLike, doc: Mapping[str, Any], *, cameras: Sequence[str],
                     frames: Sequence[int] | None = None, title: str = "studiocap reconstruct") -> Path:
    """``OUT/report.html`` of a reconstruction from its ``report.json`` document and overlays.

    Parameters
    ----------
    out : path
        The reconstruction output folder (its ``overlays/`` pictures are linked, not copied).
    doc : mapping
        The ``report.json`` document.
    cameras : sequence of str
    frames : sequence of int, optional
        Frames whose pictures are shown; default the first, middle and last written.
    title : str

    Returns
    -------
    Path
    """
    out = Path(out)
    rows = list(doc.get("frames", []))
    written = [int(r["frame"]) for r in rows]
    if frames is None:
        frames = sorted({written[0], written[len(written) // 2], written[-1]}) if written else []
    rep = Report(out, title=title)
    rep.paragraph(f"Fitted to {doc.get('fit_to', 'silhouettes')}; {len(written)} frames.")
    warnings = list(doc.get("warnings", []))
    if warnings:
        rep.heading("Warnings")
        for w in warnings:
            rep.paragraph(w)
    table = []
    for c in cameras:
        iou = [r["silhouette_iou"][c] for r in rows if c in r.get("silhouette_iou", {})]
        kp = [r["keypoint_model_px"][c] for r in rows if c in r.get("keypoint_model_px", {})]
        table.append((c, float(np.mean(iou)) if iou else "", float(np.mean(kp)) if kp else ""))
    rep.heading("Per camera")
    rep.table(table, header=("camera", "mean IoU", "model joints to 2D keypoints, RMS [px]"))
    for c in cameras:
        pics = []
        for f in frames:
            for sub, what in ((Path("overlays") / c, "silhouettes"), (Path("overlays") / "keypoints" / c, "keypoints")):
                p = out / sub / f"{int(f):06d}.png"
                if p.is_file():
                    pics.append((p, f"{c} frame {f}: {what}"))
        if pics:
            rep.heading(f"Camera {c}", level=3)
            for p, cap in pics:
                rep.figure(p, caption=cap, width=360)
    return rep.write()
