"""Landmark vision on synthetic images of known position (docs/hardware_protocol.md "Camera"):
error below 0.5 mm RMS at the stated resolution (640 x 480, 0.5 mm/px); no landmark, no position."""

import math

import numpy as np
import pytest

from mmam_bridge.calibration import Calibration
from mmam_bridge.errors import BridgeError
from mmam_bridge.landmark import CameraModel, find_landmark, image_to_array, render_landmark

CAL = Calibration(camera_px_per_m=2000.0, camera_u0_px=320.0)  # 0.5 mm per pixel
ISSUE_BOUND_M = 0.5e-3


@pytest.mark.parametrize(("blur", "noise"), [(1.0, 3.0), (2.0, 8.0), (0.0, 0.0)])
def test_positions_are_found_well_below_half_a_millimetre_rms(blur, noise):
    camera = CameraModel(blur_sigma_px=blur, noise_grey=noise)
    rng = np.random.default_rng(11)
    errors = []
    for _ in range(200):
        y = rng.uniform(-0.14, 0.14)  # the 280 mm inside a 320 mm field
        found = find_landmark(render_landmark(camera, CAL.camera_u0_px + CAL.camera_px_per_m * y, rng))
        assert found is not None
        errors.append(CAL.camera_position(found.u_px) - y)
    rms = math.sqrt(float(np.mean(np.square(errors))))
    assert rms < ISSUE_BOUND_M
    # The centroid of a symmetric disc is unbiased; pixel noise averages over ~200 px: measured
    # 0.005-0.02 mm here, so a tenth of the issue's bound is a strict check still.
    assert rms < ISSUE_BOUND_M / 10


def test_no_landmark_gives_none_never_a_position():
    rng = np.random.default_rng(2)
    camera = CameraModel()
    assert find_landmark(render_landmark(camera, None, rng)) is None  # dropout: noise only
    assert find_landmark(render_landmark(camera, -50.0, rng)) is None  # out of view
    img = render_landmark(camera, None, rng)
    img[100, 100] = 255  # a hot pixel is no landmark (area below min_area)
    assert find_landmark(img) is None


def test_the_largest_blob_in_range_wins():
    rng = np.random.default_rng(3)
    img = render_landmark(CameraModel(radius_px=8), 400.0, rng)
    small = render_landmark(CameraModel(radius_px=5, noise_grey=0), 100.0, rng)
    img = np.maximum(img, small)
    assert find_landmark(img).u_px == pytest.approx(400.0, abs=0.05)


def test_image_fields_are_checked():
    arr = image_to_array(2, 3, "mono8", 4, bytes(range(8)))
    assert arr.tolist() == [[0, 1, 2], [4, 5, 6]]
    with pytest.raises(BridgeError, match="only mono8"):
        image_to_array(2, 3, "rgb8", 9, bytes(18))
    with pytest.raises(BridgeError, match="do not hold"):
        image_to_array(2, 3, "mono8", 3, bytes(5))
    with pytest.raises(BridgeError, match="2-D uint8"):
        find_landmark(np.zeros((4, 4)))
