"""Hand-centring feedback: the search of window shifts finds where the hand is."""

import numba
import numpy as np
import pytest

from vplnet.data import Window
from vplnet.live import CentringSearch

PAD = 24


def _frame(img, dx, dy):
    """The window ``img`` placed off centre by (dx, dy) in a frame padded with its edges."""
    f = np.pad(img, PAD, mode="edge")
    return np.roll(np.roll(f, dy, axis=0), dx, axis=1)


@pytest.fixture(scope="module")
def search(trained):
    window = Window(rect=(PAD, PAD, 81, 59))
    return CentringSearch(trained["model"], window, max_shift=3), window


def test_unshifted_search_window_matches_apply(search, held_out):
    s, window = search
    frame = _frame(held_out["gesture:left"][0], 0, 0)
    shifts, X, _ = s.windows(frame.astype(np.float32) / 255)
    centre = X[shifts.index((0, 0))]
    # same pixels here (the window is the crop at scale 1), so the same window exactly
    np.testing.assert_allclose(centre, window.apply(frame).ravel(), atol=1e-6)


def test_cue_words():
    from vplnet.live._centring import CentringCue  # noqa: F401 (the type the search returns)

    class Fixed(CentringSearch):
        def windows(self, grey):
            shifts = [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
            X = np.zeros((9, 4779), np.float32)
            return shifts, X, (0.5, 0.25)  # one window pixel = 2 px across, 4 px down

    class Model:
        def __init__(self, best):
            self.best = best

        def reconstruction_error(self, X):
            e = np.full(len(X), 10.0)
            e[self.best] = 5.0
            return e

    frame = np.zeros((20, 20), np.uint8)
    assert Fixed(Model(4), Window()).search(frame).text == "hand centred"
    cue = Fixed(Model(8), Window()).search(frame)  # shift (+1, +1): right and low
    assert cue.text == "move the hand 2 px left, 4 px away from you" and (cue.dx, cue.dy) == (2, 4)
    cue = Fixed(Model(0), Window()).search(frame)
    assert cue.text == "move the hand 2 px right, 4 px towards you"


def test_cue_points_back_to_the_centre(trained):
    from vplnet.data import make_hand_camera_set

    s = CentringSearch(trained["model"], Window(rect=(PAD, PAD, 81, 59)), max_shift=4)
    data = make_hand_camera_set(60, 0, random_state=1)
    frames = [np.round(img * 255).astype(np.uint8) for img in data.images]
    rates = {}
    threads = numba.get_num_threads()
    numba.set_num_threads(1)  # as in the loop: one window batch at a time
    try:
        for dx, dy in [(0, 0), (4, 0), (0, 4)]:
            got = np.array([(c.dx, c.dy) for c in (s.search(_frame(f, dx, dy))
                                                    for f in frames)])
            rates[dx, dy] = float(((np.sign(got[:, 0]) == np.sign(dx))
                                   & (np.sign(got[:, 1]) == np.sign(dy))).mean())
    finally:
        numba.set_num_threads(threads)
    # The synthetic hands already sit up to 3.5 px off centre, so the "true" centre is fuzzy.
    # Measured on these 60 windows: unshifted 0.83 "centred"; 4 px shifts told the right
    # way back 0.65 (right, also left), 0.78 (down; up 0.77).
    assert rates[0, 0] >= 0.7, rates
    assert min(rates[k] for k in rates if k != (0, 0)) >= 0.5, rates


def test_scaled_frame_reports_frame_pixels(trained, held_out):
    from PIL import Image

    img = held_out["gesture:left"][1]
    big = np.asarray(Image.fromarray(np.pad(img, PAD, mode="edge")).resize(
        ((81 + 2 * PAD) * 4, (59 + 2 * PAD) * 4), Image.Resampling.NEAREST))
    window = Window(rect=(PAD * 4, PAD * 4, 81 * 4, 59 * 4))
    s = CentringSearch(trained["model"], window, max_shift=3)
    cue = s.search(np.roll(big, 8, axis=1))  # 8 frame pixels = 2 window pixels right
    assert (cue.dx, cue.dy) == (8, 0) and cue.text == "move the hand 8 px left"


def test_a_component_that_hardly_lowers_the_error_is_dropped():
    """The cue's rule (issue 21): the best shift (2, -1) keeps its y component only when the
    shift without it, (2, 0), explains the window clearly worse (> 1.12 x the best error);
    with ``min_axis_gain=0`` the plain minimum is kept."""
    shifts = [(dx, dy) for dy in (-1, 0, 1) for dx in (-2, -1, 0, 1, 2)]
    at = {s: i for i, s in enumerate(shifts)}

    def errors(e_without_dy):
        err = np.full(len(shifts), 10.0)
        err[at[(2, -1)]], err[at[(2, 0)]], err[at[(0, -1)]] = 5.0, e_without_dy, 9.0
        return err

    s = CentringSearch(None, Window(), max_shift=2)
    assert s.pick(shifts, errors(5.5)) == ((2, 0), 5.5, 10.0)  # flat along y: dropped
    assert s.pick(shifts, errors(5.7)) == ((2, -1), 5.0, 10.0)  # 5.7 > 1.12 x 5: kept
    plain = CentringSearch(None, Window(), max_shift=2, min_axis_gain=0)
    assert plain.pick(shifts, errors(5.5)) == ((2, -1), 5.0, 10.0)
    # not clearly better than no shift (min_gain): centred
    flat = np.full(len(shifts), 10.0)
    flat[at[(2, -1)]] = 9.5
    assert s.pick(shifts, flat) == ((0, 0), 10.0, 10.0)
    with pytest.raises(ValueError, match=r"min_axis_gain=-1 should be a number in \[0, 10\)"):
        CentringSearch(None, Window(), min_axis_gain=-1)
