"""Tests of toolkit.image_quality: PSNR, SSIM, the person's box, both protocols."""

from __future__ import annotations

import math

import numpy as np
import pytest

from toolkit.image_quality import compare_views, mask_box, psnr, ssim


def test_psnr_by_hand():
    a = np.zeros((4, 4, 3))
    assert psnr(a + 1, a) == pytest.approx(20 * math.log10(255))  # MSE 1
    assert psnr(a + 255, a) == pytest.approx(0.0)
    assert psnr(a, a) == math.inf


def test_ssim_identity_and_order():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 255, (32, 32, 3))
    assert ssim(x, x) == pytest.approx(1.0)
    assert ssim(x + rng.normal(0, 5, x.shape), x) > ssim(x + rng.normal(0, 40, x.shape), x)


def test_mask_box():
    m = np.zeros((10, 12), bool)
    m[2:5, 3:7] = True
    assert mask_box(m) == (3, 7, 2, 5)
    assert mask_box(m, margin_px=3) == (0, 10, 0, 8)
    assert mask_box(np.zeros((3, 3), bool)) == (0, 0, 0, 0)


def test_compare_views_box_and_whole_image():
    rng = np.random.default_rng(2)
    img = rng.uniform(0, 255, (40, 40, 3))
    mask = np.zeros((40, 40), bool)
    mask[10:30, 15:25] = True
    alpha = mask.astype(float)
    q = compare_views(img, alpha, img, mask)
    assert q.psnr_box_db == math.inf and q.ssim_box == pytest.approx(1.0)
    noisy = img + rng.normal(0, 10, img.shape)
    q = compare_views(noisy, alpha, img, mask)
    # the same error over fewer pixels: the whole-image figure is the higher one
    assert q.psnr_image_db > q.psnr_box_db
    assert q.box == (11, 29, 6, 34)


def test_bad_input():
    with pytest.raises(ValueError, match="same shape"):
        psnr(np.zeros((2, 2)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="too small"):
        ssim(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="neither"):
        compare_views(np.zeros((8, 8, 3)), np.zeros((8, 8)), np.zeros((8, 8, 3)), np.zeros((8, 8), bool))
