"""The collection loop (vplnet.live.Collector): what a press, a hold and a click record,
exactly, frame by frame; one class at a time; stability; counts; the window check; the end.
The browser and the command line are in tests/cli/test_cli_collect.py."""

import numpy as np
import pytest

from vplnet.data import SetAppender, Window, load_image_set
from vplnet.live import CollectError, Collector, FrameSource, LiveView

CLASSES = ["gesture:left", "gesture:right", "object:cube"]


class Scripted(FrameSource):
    """``n`` frames (frame k: a 40 x 60 grey image of value k); ``script[k]`` -- a list of
    (action, label) -- is sent to the collector before frame k is delivered."""

    name = "scripted frames"

    def __init__(self, n, script=None, size=(40, 60)):
        super().__init__()
        self.n, self.script, self.size = n, dict(script or {}), size
        self.collector = None
        self.k = 0
        self.closed = 0

    def _read(self):
        if self.k >= self.n:
            return None
        for action, label in self.script.get(self.k, ()):
            self.collector.on_input(action, label)
        img = np.full(self.size, self.k % 256, np.uint8)
        self.k += 1
        return img

    def _close(self):
        self.closed += 1


def collect(tmp_path, n, script, *, every=5, window=None, classes=CLASSES, settle=0, **kw):
    """A run over ``Scripted(n, script)``: settle 0 unless given (frames by the count)."""
    src = Scripted(n, script)
    with SetAppender(tmp_path / "set", window=window or Window(), classes=classes) as app:
        c = Collector(src, app, every=every, settle=settle, **kw)
        src.collector = c
        stats = c.run()
    return c, stats, src


def rows(tmp_path):
    data = load_image_set(tmp_path / "set")
    return data


def values(data):
    """The grey value of every captured frame (= the frame's index)."""
    return [int(np.asarray(data.windows(Window(size=(60, 40))))[i].max() * 255 + 0.5)
            for i in range(len(data))]


def test_a_hold_records_the_frame_after_the_press_then_every_nth(tmp_path):
    # pressed before frame 3, released before frame 15: frames 3..14 held (12 frames)
    c, stats, src = collect(tmp_path, 20, {3: [("press", "gesture:left")],
                                           15: [("release", "gesture:left")]})
    data = rows(tmp_path)
    assert len(data) == 1 + (12 - 1) // 5 == 3
    assert values(data) == [3, 8, 13]
    assert list(data.targets[:, 0]) == ["left"] * 3 and set(data.groups) == {"session-1"}
    assert stats.captures == {"gesture:left": 3, "gesture:right": 0, "object:cube": 0}
    assert stats.frames == 20 and "ended after 20 frames" in stats.end_reason
    assert src.closed == 1
    assert c.counts["gesture:left"] == 3


@pytest.mark.parametrize("every,held,expected", [(1, 4, 4), (2, 5, 3), (5, 5, 1), (5, 6, 2)])
def test_the_number_of_captures_is_one_plus_held_minus_one_over_every(tmp_path, every, held,
                                                                      expected):
    collect(tmp_path, 12, {1: [("press", "gesture:right")],
                           1 + held: [("release", "gesture:right")]}, every=every)
    assert len(rows(tmp_path)) == expected


def test_a_click_quicker_than_a_frame_records_exactly_one(tmp_path):
    collect(tmp_path, 6, {2: [("press", "gesture:left"), ("release", "gesture:left")],
                          4: [("press", "object:cube"), ("release", "object:cube")]})
    data = rows(tmp_path)
    assert values(data) == [2, 4]
    assert [tuple(t) for t in data.targets] == [("left", "", ""), ("", "cube", "stable")]


def test_one_class_at_a_time_and_the_stability_of_the_press(tmp_path):
    logs = []
    _, stats, _ = collect(tmp_path, 10, {
        1: [("stability", "unstable"), ("press", "object:cube")],
        2: [("press", "gesture:left")],  # refused: cube is held
        3: [("stability", "semi-stable")],  # the hold keeps its own
        4: [("release", "gesture:left"), ("release", "object:cube"),
            ("press", "object:cube")],
        5: [("release", "object:cube")]}, every=2, log=logs.append)
    data = rows(tmp_path)
    assert [tuple(t) for t in data.targets] == [("", "cube", "unstable")] * 2 + [
        ("", "cube", "semi-stable")]
    assert values(data) == [1, 3, 4]
    assert stats.refused == [("gesture:left not recorded: release object:cube first (one "
                              "class at a time)")]
    assert logs == stats.refused


def test_a_refused_press_is_refused_to_the_view_too(tmp_path):
    """on_input returns False for the second class: the view does not hold it (409), so
    the page does not show it held; the first stays held and records."""
    src = Scripted(6)
    with SetAppender(tmp_path / "set", window=Window(), classes=CLASSES) as app:
        c = Collector(src, app, every=1, settle=0)
        src.collector = c
        assert c.on_input("press", "gesture:left") is None
        assert c.on_input("press", "gesture:right") is False
        assert c.on_input("release", "gesture:left") is None
        with LiveView(controls=c.controls, on_input=c.on_input) as view:
            c.view = view
            assert view.handle_input("press", "gesture:left") == (200, "ok")
            status, text = view.handle_input("press", "object:cube")
            assert status == 409 and "'object:cube' refused" in text
            assert view.held == {"gesture:left"}
            assert view.state()["status_text"] == ("object:cube not recorded: release "
                                                   "gesture:left first (one class at a time)")
            c.run(view)
            view.handle_input("release", "gesture:left")
    assert [t[0] for t in rows(tmp_path).targets] == ["left"] * 6
    assert len(c.stats.refused) == 2


def test_counts_include_the_set_s_earlier_rows_and_a_new_session_continues_it(tmp_path):
    collect(tmp_path, 4, {0: [("press", "gesture:left"), ("release", "gesture:left")]})
    c, stats, _ = collect(tmp_path, 4, {1: [("press", "gesture:left")],
                                        3: [("release", "gesture:left")]}, every=1)
    assert c.counts == {"gesture:left": 3, "gesture:right": 0, "object:cube": 0}
    assert stats.captures["gesture:left"] == 2
    data = rows(tmp_path)
    assert list(data.groups) == ["session-1", "session-2", "session-2"]


def test_the_view_gets_every_frame_with_its_window_and_rectangle_and_the_counts(tmp_path):
    src = Scripted(8, {2: [("press", "gesture:left")], 4: [("release", "gesture:left")]},
                   size=(40, 60))
    window = Window(rect=(10, 5, 40, 30))
    with SetAppender(tmp_path / "set", window=window, classes=CLASSES) as app:
        c = Collector(src, app, every=1, settle=0)
        src.collector = c
        with LiveView(controls=c.controls, on_input=c.on_input) as view:
            c.run(view)
            s = view.state()
    assert s["rect"] == [10, 5, 40, 30] and s["frame_size"] == [60, 40] and s["has_window"]
    assert s["counts"] == {"gesture:left": 2, "gesture:right": 0, "object:cube": 0}
    assert s["status_text"].startswith("saved 2 windows of gesture:left this session")
    assert c.controls.classes == CLASSES
    assert c.controls.stability == ["stable", "semi-stable", "unstable"]
    assert c.controls.keys["gesture:left"] == "1"


def test_a_frame_the_window_does_not_fit_ends_the_run_before_any_capture(tmp_path):
    with pytest.raises(CollectError, match=r"scripted frames: frame 0: Window rect=\(0, 0, 100, 100\) "
                       r"\(pixels\) reaches outside the image of 60 x 40 pixels"):
        collect(tmp_path, 5, {0: [("press", "gesture:left")]},
                window=Window(rect=(0, 0, 100, 100)))
    assert len((tmp_path / "set" / "labels.csv").read_text().splitlines()) == 1


def test_max_frames_and_an_interrupt_end_the_run_with_the_source_closed(tmp_path):
    _, stats, src = collect(tmp_path, 50, {}, max_frames=7)
    assert stats.frames == 7 and stats.end_reason == "max_frames=7 reached"
    assert src.closed == 1

    class Interrupted(Scripted):
        def _read(self):
            if self.k == 3:
                raise KeyboardInterrupt
            return super()._read()

    src = Interrupted(10, {0: [("press", "gesture:left")]})
    with SetAppender(tmp_path / "set", window=Window(), classes=CLASSES) as app:
        c = Collector(src, app, every=1, settle=0)
        src.collector = c
        stats = c.run()
    assert stats.interrupted and stats.end_reason == "interrupted (SIGINT)"
    assert stats.captures["gesture:left"] == 3 and src.closed == 1
    assert len(rows(tmp_path)) == 3


def test_a_refused_capture_ends_its_hold_and_says_why(tmp_path):
    # a set whose object rows carry no stability refuses one with a stability
    with SetAppender(tmp_path / "set", window=Window(), classes=CLASSES) as app:
        app.append(np.zeros((40, 60), np.uint8), object="cube")
    logs = []
    _, stats, _ = collect(tmp_path, 6, {1: [("press", "object:cube")]}, log=logs.append)
    assert stats.captures["object:cube"] == 0
    assert len(stats.refused) == 1 and "object:cube not recorded" in stats.refused[0]
    assert "the set's object rows carry none" in stats.refused[0]
    assert len(rows(tmp_path)) == 1


def test_arguments_are_checked(tmp_path):
    with SetAppender(tmp_path / "set", window=Window(), classes=CLASSES) as app:
        with pytest.raises(ValueError, match="every=0 should be an integer >= 1"):
            Collector(Scripted(1), app, every=0)
        with pytest.raises(ValueError, match="max_fps=0 should be a number > 0"):
            Collector(Scripted(1), app, max_fps=0)
        with pytest.raises(TypeError, match="source: a list; expected a vplnet.live.FrameSource"):
            Collector([np.zeros((4, 4))], app)
    with SetAppender(tmp_path / "other", window=Window()) as app, \
            pytest.raises(ValueError, match="open the SetAppender with classes="):
        Collector(Scripted(1), app)


def test_the_simulated_camera_shows_what_is_held():
    sim = pytest.importorskip("vplnet.sim")
    from vplnet.live._collect_sim import CollectSimSource

    try:
        scene = sim.HandCameraScene(81, 59)
    except sim.SimUnavailable as exc:
        pytest.skip(f"no simulator here: {exc}")
    shown = [None]
    try:
        with CollectSimSource(scene, shown=lambda: shown[0], max_frames=40) as src:
            it = iter(src)
            frames = [next(it)]
            for label in ("gesture:left", "object:bolt", "object:mug", "gesture:none"):
                shown[0] = label  # object:mug: not modelled, the empty table
                frames.append(next(it))
    finally:
        scene.close()
    empty, left, bolt, mug, none = (f.image.astype(float) for f in frames)
    # each frame says what it shows: the empty table is the background class
    assert [f.shows for f in frames] == ["gesture:none", "gesture:left", "object:bolt",
                                         "gesture:none", "gesture:none"]
    np.testing.assert_array_equal(none, empty)
    assert np.abs(left - empty).mean() > 5 and np.abs(bolt - empty).mean() > 1
    np.testing.assert_array_equal(mug, empty)
    assert CollectSimSource.known("gesture:up") and not CollectSimSource.known("gesture:wave")
    assert CollectSimSource.known("gesture:none")


def test_the_simulated_camera_keeps_a_cameras_pace_when_asked():
    sim = pytest.importorskip("vplnet.sim")
    import time

    from vplnet.live._collect_sim import CollectSimSource

    try:
        scene = sim.HandCameraScene(32, 24)
    except sim.SimUnavailable as exc:
        pytest.skip(f"no simulator here: {exc}")
    try:
        with pytest.raises(ValueError, match=r"fps=0 should be a number > 0"):
            CollectSimSource(scene, fps=0)
        with CollectSimSource(scene, fps=50, max_frames=11) as src:
            t0 = time.perf_counter()
            stamps = [f.t_ns for f in src]
            wall = time.perf_counter() - t0
    finally:
        scene.close()
    # 11 frames at 50 frames/s: the 11th is due 10 periods (0.2 s) after the first
    assert len(stamps) == 11 and wall >= 0.19
    assert np.median(np.diff(stamps)) >= 0.9 * 20e6


# -- what a press records: frames that show the class (issue 21, item 2) -------------------
class Clocked(Scripted):
    """``Scripted`` with a clock: frame k is read at ``k * step`` seconds (exact binary
    fractions), the time the collector's settle is counted on."""

    def __init__(self, n, script=None, step=0.125):
        super().__init__(n, script)
        self.step, self.now = step, 0.0

    def _read(self):
        self.now = self.k * self.step
        return super()._read()


class StatusView:
    """What the collector tells a view (no server): every status line, in order."""

    def __init__(self):
        self.lines = []

    def set_status_text(self, text):
        self.lines.append(text)

    def set_counts(self, counts):
        pass

    def update_frame(self, image, **kw):
        pass


def settled_collect(tmp_path, n, script, *, settle=0.25, every=2):
    src = Clocked(n, script)
    view = StatusView()
    with SetAppender(tmp_path / "set", window=Window(), classes=CLASSES) as app:
        c = Collector(src, app, every=every, settle=settle, clock=lambda: src.now)
        src.collector = c
        stats = c.run(view)
    return c, stats, view.lines


def test_at_a_camera_a_hold_records_from_the_settle_time_on_and_says_it_is_settling(tmp_path):
    # pressed as frame 2 is read (t = 0.25 s); settle 0.25 s: frames 2 and 3 are not
    # recorded (0 and 0.125 s after the press), frame 4 (0.25 s) is the first, then every
    # 2nd while held; released before frame 9
    _, stats, said = settled_collect(tmp_path, 12, {2: [("press", "gesture:left")],
                                                    9: [("release", "gesture:left")]})
    assert values(rows(tmp_path)) == [4, 6, 8]
    assert said[1] == ("gesture:left: settling -- the first window 0.25 s after the press, "
                       "then every 2nd frame while held")
    assert said[2].startswith("saved 1 windows of gesture:left this session")
    assert said[0].startswith("hold a class button (or its key) to record: the first frame "
                              "0.25 s after the press (time to show it), then every 2nd")
    assert stats.captures["gesture:left"] == 3 and not stats.refused


def test_a_click_shorter_than_the_settle_records_exactly_one_window_once_settled(tmp_path):
    _, stats, said = settled_collect(tmp_path, 10, {
        2: [("press", "gesture:left"), ("release", "gesture:left")],
        3: [("press", "object:cube")],  # refused: the click still waits for its window
        6: [("press", "gesture:right"), ("release", "gesture:right")],
        7: [("press", "gesture:right")]})  # again before its window: a hold from frame 6
    data = rows(tmp_path)
    assert values(data) == [4, 8]  # left at 0.25 s after its press; right likewise
    assert list(data.targets[:, 0]) == ["left", "right"]
    assert stats.refused == [("object:cube not recorded: gesture:left waits for its window "
                              "(one class at a time)")]
    assert said.count("gesture:left: settling -- the first window 0.25 s after the press, "
                      "then every 2nd frame while held") == 1


def test_settle_zero_is_the_frame_after_the_press_and_bad_settles_are_refused(tmp_path):
    _, _, said = settled_collect(tmp_path, 5, {1: [("press", "gesture:left"),
                                                   ("release", "gesture:left")]}, settle=0)
    assert values(rows(tmp_path)) == [1]
    assert "record: the frame after the press" in said[0] and not any("settling" in s
                                                                      for s in said)
    with SetAppender(tmp_path / "other", window=Window(), classes=CLASSES) as app:
        for bad in (-0.1, float("nan"), float("inf"), True, "0.3"):
            with pytest.raises(ValueError, match=r"settle=.* should be a number of seconds "
                                                 r">= 0"):
                Collector(Scripted(1), app, settle=bad)


@pytest.fixture(scope="module")
def scene():
    sim = pytest.importorskip("vplnet.sim")
    try:
        s = sim.HandCameraScene(81, 59)
    except sim.SimUnavailable as exc:
        pytest.skip(f"no simulator here: {exc}")
    yield s
    s.close()


class PressAfterRender:
    """A simulated camera whose script runs *after* a frame is rendered (the race of a
    press that comes between the render and the collector's look at the frame): the
    rendered frame showed what was shown before the press."""

    def __init__(self, scene, script, n):
        from vplnet.live._collect_sim import CollectSimSource

        script = dict(script)

        class Source(CollectSimSource):
            def _read(inner):
                k = inner._k
                img = super()._read()
                for action, label in script.get(k, ()):
                    inner.collector.on_input(action, label)
                return img

        self.source = Source(scene, max_frames=n)


def sim_collect(tmp_path, scene, script, n, *, every=1, classes=CLASSES + ["gesture:none"],
                **kw):
    src = PressAfterRender(scene, script, n).source
    with SetAppender(tmp_path / "set", window=Window(), classes=classes) as app:
        c = Collector(src, app, every=every, **kw)
        src.shown = c.showing
        src.collector = c
        stats = c.run()
    return c, stats


def empty_table(scene):
    from vplnet.live._collect_sim import CollectSimSource

    with CollectSimSource(scene, max_frames=1) as src:
        frame = next(iter(src))
    assert frame.shows == "gesture:none"
    return np.asarray(Window().apply(frame.image), float).ravel() * 255  # as the set cuts it


def test_in_the_simulator_the_first_capture_of_a_hold_shows_the_class(tmp_path, scene):
    """The race of issue 21: a press between the render of the empty table and the
    collector's look at it.  The empty table is not captured as 'left' (the old collector
    saved it as the first window of the hold): the first capture is the instructor's
    hand, and so is every capture; a click in the same race records one window, of the
    gesture."""
    empty = empty_table(scene)
    _, stats = sim_collect(tmp_path, scene, {3: [("press", "gesture:left")],
                                             8: [("release", "gesture:left")],
                                             10: [("press", "gesture:right"),
                                                  ("release", "gesture:right")]}, 14,
                           settle=5.0)  # the settle time is not the simulator's rule
    data = rows(tmp_path)
    X = np.asarray(data.windows(Window()), float) * 255
    # rendered after the press: frames 4..7 (the release came before frame 8 was looked
    # at), then the click's frame 11
    assert list(data.targets[:, 0]) == ["left"] * 4 + ["right"]
    diff = np.abs(X - empty.reshape(1, -1)).mean(axis=1)
    assert diff.min() > 5, diff  # the empty table differs from every capture
    assert not stats.refused


def test_the_background_class_captures_the_empty_table(tmp_path, scene):
    empty = empty_table(scene)
    _, stats = sim_collect(tmp_path, scene, {1: [("press", "gesture:left")],
                                             3: [("release", "gesture:left")],
                                             4: [("press", "gesture:none")],
                                             8: [("release", "gesture:none")]}, 10)
    data = rows(tmp_path)
    # left: frame 2 (rendered after the press); none: frames 4..7 (frame 4, rendered
    # just before the press, shows the empty table too)
    assert list(data.targets[:, 0]) == ["left"] + ["none"] * 4
    X = np.asarray(data.windows(Window()), float) * 255
    assert np.abs(X[0] - empty.ravel()).mean() > 5
    np.testing.assert_allclose(X[1:], np.repeat(empty.reshape(1, -1), 4, axis=0), atol=1)
    assert stats.captures["gesture:none"] == 4


def test_a_class_the_simulator_cannot_show_is_not_recorded_and_says_why(tmp_path, scene):
    logs = []
    _, stats = sim_collect(tmp_path, scene, {1: [("press", "object:mug")],
                                             6: [("release", "object:mug")],
                                             7: [("press", "gesture:left"),
                                                 ("release", "gesture:left")]}, 10,
                           classes=["object:mug", "gesture:left"], log=logs.append)
    assert list(rows(tmp_path).targets[:, 0]) == ["left"]
    assert stats.refused == [("object:mug not recorded: the frames of the simulated hand "
                              "camera show gesture:none, not object:mug")] == logs
