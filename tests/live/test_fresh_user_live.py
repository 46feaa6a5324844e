"""A fresh user's rough edges in the live loop (issue 20, item 4): a missing camera is
vplnet's one line (no OpenCV ``[ WARN ...]`` lines before it)."""

import subprocess
import sys

import pytest

from vplnet.data import Window
from vplnet.io import save_model

cv2 = pytest.importorskip("cv2")


@pytest.fixture(scope="module")
def calibrated_model(tmp_path_factory, trained):
    """The synthetic set's model with its calibration beside it (hands.live.json)."""
    root = tmp_path_factory.mktemp("fresh")
    path = root / "hands.npz"
    save_model(trained["model"], path, window=Window())
    trained["calibration"].save(root / "hands.live.json")
    return path


# -- a missing camera: one line on stderr, OpenCV's own logging silenced ------------------


def _no_camera(index):
    """Whether OpenCV sees no camera ``index`` here (the tests need one that is absent)."""
    from vplnet.live import CameraSource

    try:
        with CameraSource(index):
            return False
    except OSError:
        return True


def test_a_missing_camera_is_one_line_of_vplnet_and_no_opencv_warning(calibrated_model,
                                                                      tmp_path):
    if not _no_camera(99):
        pytest.skip("this machine has a camera 99")
    robot = tmp_path / "robot.jsonl"
    r = subprocess.run(
        [sys.executable, "-m", "vplnet", "live", str(calibrated_model), "--source",
         "camera:99", "--robot", f"jsonl:{robot}"],
        check=False, capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stderr
    assert "[ WARN" not in r.stderr and "VIDEOIO" not in r.stderr, r.stderr
    assert r.stderr.splitlines() == ["vplnet live: error: cannot open camera 99"], r.stderr
    assert "stop" in robot.read_text()  # the robot is still stopped on this exit


def test_opening_a_missing_camera_restores_opencvs_log_level():
    from vplnet.live import CameraSource

    log = cv2.utils.logging
    before = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_INFO)  # a level of the user's own, not the default
    try:
        with pytest.raises(OSError, match="cannot open camera 98"), CameraSource(98):
            pass
        assert log.getLogLevel() == log.LOG_LEVEL_INFO
    finally:
        log.setLogLevel(before)
