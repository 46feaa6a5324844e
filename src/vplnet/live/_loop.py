"""The live loop: frames in, end-effector commands out.

(Over 600 lines: one state machine on one thread -- the frame loop, its phases, the model
swap and the stop on every way out share the loop's state; apart, the reasoning about
when the robot stops would be spread over modules.)

Per frame: check the frame (a malformed one -- not an array, a dtype or shape the window
cannot take, or a size other than the first frame's -- is skipped and counted, and votes
"nothing"; a first frame the model's rectangle does not fit ends the run, as no frame of the
source will fit it), cut the model's window (:meth:`~vplnet.data.Window.apply`, exactly as in
training), decide (:class:`~vplnet.live.Decider`: recognition, rejection, k-of-n smoothing,
dead-man), and act:

* **guide**: the active gesture becomes a tool-frame twist (:class:`MotionController`),
  sent every frame while it lasts; when it ends, one stop;
* when the active scene is an **object** and a :class:`GraspConfig` is given: stop, grasp
  with that object's pose, then **judge** the stability over the next frames (the majority
  of ``judge_frames`` frames recognised as an object), and by the
  :class:`StabilityPolicy` accept (the loop then *holds*: no more motion), re-grasp
  (release, grasp again) or abort (release, back to guiding).

The frame-to-command latency of every frame is measured with ``time.perf_counter_ns`` from
the moment the loop received the frame from the source, split into preprocessing (the window),
classification (recognition, rejection and smoothing) and command (the controller and the
robot call), and summarised as it comes (:meth:`LoopStats.add_latency`: streaming summaries
and the last frames' values, so a run of days keeps the same memory).  A watchdog thread
stops the robot when no command has confirmed a motion for ``deadman_s`` (frames that stop
arriving cannot keep it moving); it waits and reads the time through the loop's ``clock`` (:class:`SystemClock` unless a test gives a fake one).
When the robot's link drops, the history is forgotten, so motion resumes only after a fresh
k-of-n agreement on frames seen after the reconnect.  Ctrl-C stops the robot before
:meth:`LiveLoop.run` returns (``stats.interrupted``).

**Every way a run ends sends a stop** (short of SIGKILL or a power cut, which only the robot
side's own command timeout covers: see ``docs/security.md``): the source ending, ``max_frames``,
Ctrl-C, SIGTERM and SIGHUP (in the main thread they raise
:class:`~vplnet.live._signals.Terminated`, see :func:`~vplnet.live._signals.stop_on_signals`),
an exception in the loop (the source, the model, the view), and an exception in any other
thread while the loop runs (the dead-man watchdog, the view's server, the robot's transport):
that one stops the robot at once from the failing thread, the loop ends before its next
frame and :meth:`LiveLoop.run` raises :class:`LiveLoopError` after the final stop.  Every
grasp pose is cut to the workspace (:meth:`MotionController.clamp_grasp`) and every twist
to the speed limit before it is sent; once a thread has failed, no motion leaves (every
command is a stop).

**Recording** (``recorder=``, e.g. :class:`~vplnet.live.McapRecorder`): the loop calls
``recorder.start(config)`` once (:meth:`LiveLoop.run_config`), then for every frame, after
its command has left, ``recorder.frame(frame, window)`` and ``recorder.decision(decision,
phase, age_ns)``; ``recorder.command(twist, sent, t_ns)`` for every twist sent (stops
included, also from the watchdog's thread; ``t_ns`` when it was sent, ns since the epoch;
a frame's commands are recorded once the last of them has left), ``recorder.action(message, sent)`` for grasps and
releases, and ``recorder.status(event)`` for the link going down or up, a change of the
robot's status, a dead-man stop and the run's end.  A recorder that raises is a failing
thread: the robot is stopped at once and :meth:`LiveLoop.run` raises
:class:`LiveLoopError` ("the recorder failed (...)").

**Teaching** (``teacher=``, a :class:`~vplnet.live.Teacher`): after every processed frame
the loop hands it over (``teacher.frame(frame, window, decision)``: what a label button
labels) and polls (``teacher.poll()``, never blocking); a refit that was accepted is swapped
in between two frames by :meth:`LiveLoop.swap_model`: the robot is sent a stop first and
held (no motion command leaves while the model file is loaded and verified and the
decider's model, channels and calibration are replaced together), the smoothing history is
forgotten (motion needs ``k`` fresh frames of the new model), and the swap is logged,
counted (``stats.swaps``) and recorded (``recorder.status({"event": "model swap", ...})``).
A model file that does not load is logged and the old model kept.

**Frame age**: where a source gives frames a live stamp (``Frame.stamp_ns``: a ROS topic),
each frame's age when the loop takes it (now minus the stamp, on the epoch clock) is
summarised in ``stats.frame_age`` (the last ones in ``stats.frame_age_ns``) and shown in the
view; ``stats.source_dropped`` counts the frames the source replaced by newer ones before the
loop took them (latest frame only).
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque

import numba
import numpy as np

from vplnet._version import __version__

from ._commands import STOP, StabilityPolicy, Twist
from ._decision import model_key
from ._signals import Terminated, stop_on_signals
from ._stats import LoopStats, SystemClock

__all__ = ["LiveLoop", "LiveLoopError"]


class LiveLoopError(RuntimeError):
    """A thread of the live run failed (the message says which and why); the robot was
    stopped."""

def _frame_problem(image, first_shape):
    if not isinstance(image, np.ndarray):
        return f"not an array ({type(image).__name__})"
    if image.dtype not in (np.uint8, np.uint16, np.float32, np.float64):
        return f"dtype {image.dtype} (expected uint8, uint16 or float in [0, 1])"
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (1, 3, 4))):
        return f"shape {image.shape} (expected (H, W), (H, W, 3) or (H, W, 4))"
    if first_shape is not None and image.shape != first_shape:
        return f"shape {image.shape} differs from the first frame's {first_shape}"
    return None


class LiveLoop:
    """Frames -> decisions -> commands.

    Parameters
    ----------
    window : Window
        The model's window (``Window.from_dict(model_info(path)["window"])``).
    source : FrameSource
        Opened by :meth:`run` (a context manager).
    robot : Robot
        Entered by the caller (so that its ``__exit__`` stop covers everything).
    decider : Decider
    controller : MotionController
    grasp_config : GraspConfig, optional
        Without it, objects are reported but not grasped.
    stability_policy : StabilityPolicy, optional
    judge_frames : int, default 5
        Frames recognised as an object over which the stability after closing is judged.
    centring : CentringSearch, optional
        Run on every ``centring_every``-th frame while no scene is active; the cue is logged
        when it changes (with a terminal bell if ``beep``) and shown in the view.
    view : LiveView, optional
    log : callable, optional
        ``log(str)`` for events (default: nothing).
    max_frames : int, optional
    on_frame : callable, optional
        ``on_frame(loop, frame, decision)`` after every processed frame (the scenarios use
        it to move the world and to end an episode: return True to stop).
    clock : object, optional
        The dead-man watchdog's time: ``clock.monotonic_ns()`` (now, in ns) and
        ``clock.wait(event, timeout)`` (wait for a :class:`threading.Event` or ``timeout``
        seconds; return whether it is set), called from the watchdog thread and the loop's.
        Default :class:`SystemClock` (the real one); tests pass a fake clock that moves only
        when told.  Latencies and ``stats.wall_s`` are always measured on the real
        ``time.perf_counter``, and decisions use the frames' own ``t_ns``.
    recorder : object, optional
        Records the run (:class:`~vplnet.live.McapRecorder`, or any object with its hook
        methods: see the module's documentation); entered by the caller.
    teacher : Teacher, optional
        Teaching while running (see the module's documentation): given every processed
        frame, polled after it, its accepted refits swapped in.  Closed by the caller.
    """

    def __init__(self, window, source, robot, decider, controller, *, grasp_config=None,
                 stability_policy=None, judge_frames=5, centring=None, centring_every=5,
                 beep=False, view=None, log=None, max_frames=None, on_frame=None,
                 clock=None, recorder=None, teacher=None):
        self.window, self.source, self.robot = window, source, robot
        self.decider, self.controller = decider, controller
        self.grasp_config = grasp_config
        self.policy = stability_policy or StabilityPolicy()
        self.judge_frames = int(judge_frames)
        self.centring, self.centring_every, self.beep = centring, int(centring_every), beep
        self.view = view
        self._log = log or (lambda msg: None)
        self.max_frames = max_frames
        self.on_frame = on_frame
        self.clock = SystemClock() if clock is None else clock
        self.recorder = recorder
        self.teacher = teacher
        self._swapping = False
        self._recording = recorder is not None
        self._robot_status = None
        self._deferred = None  # the commands of the frame being acted on, to record after
        self._loop_thread = None
        self.stats = LoopStats()
        self.phase = "guide"
        self.cue = None
        # the link's ups and downs since the last frame (the robot's transport thread
        # appends, the loop takes them; bounded: a link that flaps while no frame comes
        # keeps its last 64 changes, and only the last one says whether it is up)
        self._link_events = deque(maxlen=64)
        # re-entrant: a signal raised in the main thread just after it took the lock
        # must not keep the final stop (also sent from the main thread) from being sent
        self._send_lock = threading.RLock()
        self._last_motion_ns = None
        self._moving = False
        self._fault = None  # what failed in another thread, if anything
        self._faults_said = set()  # the failures logged
        robot.on_connection_change(self._link_event)

    def log(self, msg):
        """Log ``msg``; a log that cannot be written (a closed terminal after SIGHUP) never
        stops the loop, nor the stop that ends it."""
        try:
            self._log(msg)
        except Exception:  # noqa: BLE001 - the log is the least of it
            pass

    # -- robot side ------------------------------------------------------------------------
    def _link_event(self, connected):
        self._link_events.append(bool(connected))

    def _limited(self, twist):
        """``twist`` with its linear speed cut to the controller's limit (the controller
        already keeps to it; this is the last check before a command leaves)."""
        limit = getattr(self.controller, "speed_limit", None)
        v = np.asarray(twist.linear, float)
        speed = float(np.linalg.norm(v))
        if limit is None or twist.is_zero or speed <= limit * (1 + 1e-9):
            if np.isfinite(speed):
                return twist
            return STOP  # a non-finite command never leaves
        return Twist(tuple(float(x) for x in v * (limit / speed)), twist.angular, twist.frame)

    def _send(self, twist, dt):
        twist = self._limited(twist)
        if self._fault is not None or self._swapping:
            twist = STOP  # a thread failed, or a model is being swapped: no motion leaves
        with self._send_lock:
            ok = self.robot.send(twist, dt)
            if not ok:
                self.stats.dropped += 1
            if twist.is_zero:
                self.stats.stops += 1
                self._moving = False
            else:
                self.stats.motion_commands += 1
                self._moving = True
                self._last_motion_ns = self.clock.monotonic_ns()
            # after the command has left; in the loop's own frame, after the frame's last
            # command (so that recording never adds to the frame-to-command latency)
            if self._deferred is not None and threading.current_thread() is self._loop_thread:
                self._deferred.append((twist, ok, time.time_ns()))
            else:
                self._record("command", twist, ok, time.time_ns())
        return ok

    def _act_timed(self, d, dt):
        """:meth:`_act`, its commands recorded once it is done (by the caller)."""
        self._deferred = []
        try:
            self._act(d, dt)
        finally:
            deferred, self._deferred = self._deferred, None
        return deferred

    def _record_commands(self, deferred):
        for twist, ok, t_ns in deferred:
            self._record("command", twist, ok, t_ns)

    def _record(self, method, *args):
        """Call ``recorder.<method>(*args)``; a recorder that fails stops the robot and
        ends the run (and records nothing more)."""
        if not self._recording:
            return
        try:
            getattr(self.recorder, method)(*args)
        except Exception as exc:  # noqa: BLE001 - any failure of the recorder ends the run
            self._recording = False
            self._thread_failed("recorder", exc)

    def run_config(self):
        """The run's configuration, as :meth:`run` gives it to ``recorder.start``: the
        window, the model's key (sha256 of its reference vectors) and channels, the
        rejection thresholds, the smoothing, the controller, the grasp policy, the source
        and the robot (plain JSON values)."""
        d, c = self.decider, self.controller
        cal = getattr(d, "calibration", None)
        ws = getattr(c, "workspace", None)
        try:
            key = model_key(d.model)
        except Exception:  # noqa: BLE001 - a stand-in model without reference vectors
            key = None
        return {
            "vplnet": __version__, "window": self.window.to_dict(), "model_key": key,
            "channels": list(getattr(d, "channel_names", [])),
            "margin_threshold": getattr(d, "margin_threshold", None),
            "calibration": None if cal is None else cal.to_dict(),
            "k": getattr(d, "k", None), "n": getattr(d, "n", None),
            "deadman_s": getattr(d, "deadman_s", None),
            "stop_after": getattr(d, "stop_after", None),
            "controller": {"mode": getattr(c, "mode", None), "speed": getattr(c, "speed", None),
                           "step": getattr(c, "step", None),
                           "speed_limit": getattr(c, "speed_limit", None),
                           "workspace": None if ws is None else [list(ws.lo), list(ws.hi)]},
            "grasps": None if self.grasp_config is None else "configured",
            "max_regrasps": getattr(self.policy, "max_regrasps", None),
            "judge_frames": self.judge_frames, "max_frames": self.max_frames,
            "source": getattr(self.source, "name", type(self.source).__name__),
            "robot": getattr(self.robot, "name", type(self.robot).__name__)}

    def _watchdog(self, stop_event):
        try:
            self._watch(stop_event)
        except BaseException as exc:  # noqa: BLE001 - the dead-man must not die silently
            self._thread_failed("dead-man watchdog", exc)

    def _thread_failed(self, where, exc):
        """Another thread failed while the loop runs: stop the robot now, from this thread;
        the loop ends before its next frame (and :meth:`run` raises)."""
        if self._fault is None:
            self._fault = f"the {where} failed ({type(exc).__name__}: {exc})"
        said = f"{type(exc).__name__}: {exc}"  # one line per failure (a recorder whose
        if said not in self._faults_said:      # writer failed also fails the next hook)
            self._faults_said.add(said)
            self.log(f"the {where} failed ({said}); stopping the robot")
        try:
            self._send(STOP, None)
        except Exception:  # noqa: BLE001 - the robot itself may be what failed
            pass

    def _excepthook(self, args):
        if args.exc_type is SystemExit:
            return
        name = args.thread.name if args.thread is not None else "a"
        self._thread_failed(f"thread {name!r}", args.exc_value)

    def _watch(self, stop_event):
        period = max(self.decider.deadman_s / 4, 0.01)
        while not self.clock.wait(stop_event, period):
            with self._send_lock:
                late = (self._moving and self._last_motion_ns is not None
                        and self.clock.monotonic_ns() - self._last_motion_ns
                        > self.decider.deadman_s * 1e9)
            if late:
                self.log("dead-man: no frame confirmed the motion for "
                         f"{self.decider.deadman_s:g} s; stopping")
                self._send(STOP, None)
                self._record("status", {"event": "dead-man stop",
                                        "deadman_s": self.decider.deadman_s})

    def _stop_if_moving(self):
        if self._moving:
            self._send(STOP, None)

    # -- the loop --------------------------------------------------------------------------
    def run(self):
        """Run until the source ends, ``max_frames``, ``on_frame`` says stop, Ctrl-C or
        SIGTERM / SIGHUP; the robot is sent a stop in every case.

        Raises
        ------
        LiveLoopError
            Another thread failed (after the stop was sent).
        """
        with stop_on_signals() as signals:
            return self._run_guarded(signals)

    def _run_guarded(self, signals):
        stats = self.stats
        stop_event = threading.Event()
        dog = threading.Thread(target=self._watchdog, args=(stop_event,), daemon=True,
                               name="vplnet-deadman")
        start = time.perf_counter()
        hook = threading.excepthook
        threading.excepthook = self._excepthook
        threads = numba.get_num_threads()
        try:
            self._record("start", self.run_config())
            dog.start()
            # one numba thread: a single window gains nothing from parallel tiles but their
            # hand-over costs, and on a loaded machine a second thread waits for a core
            # (one recognise on the shared 2-core machine: 2.0 ms in parallel, 0.2 ms on one)
            numba.set_num_threads(1)
            try:
                if self._fault is None:  # (a recorder that failed at the start: no source)
                    with self.source as source:
                        self._run(source, signals)
                        if not stats.end_reason:
                            stats.end_reason = source.end_reason or "stopped"
            except Exception:
                # a signal came first: the source's error is its doing (the handler's
                # exception cut a read short), so the run ends as the signal's
                if signals["signum"] is not None:
                    raise Terminated(signals["signum"]) from None
                raise
        except KeyboardInterrupt as exc:
            if self._fault is None:
                stats.interrupted = True
                stats.signal = exc.signame if isinstance(exc, Terminated) else "SIGINT"
                stats.end_reason = ("interrupted (Ctrl-C)" if stats.signal == "SIGINT"
                                    else f"interrupted ({stats.signal})")
        finally:
            try:
                numba.set_num_threads(threads)
            finally:
                stop_event.set()
                try:
                    self._send(STOP, None)  # always leave the robot standing
                finally:
                    threading.excepthook = hook
                    dog.join(1.0)
                    stats.wall_s = time.perf_counter() - start
                    stats.source_dropped = self.source_dropped_now()
        self._record("status", {"event": "end",
                                "end_reason": self._fault or stats.end_reason,
                                "stats": stats.to_dict()})
        if self._fault is not None:
            stats.end_reason = self._fault
            raise LiveLoopError(f"{self._fault}; robot stopped")
        return stats

    def _run(self, source, signals):
        stats = self.stats
        self._loop_thread = threading.current_thread()
        first_shape = None
        prev_t = None
        for frame in source:
            if self._fault is not None:  # another thread failed: end here (run raises)
                return
            if signals["signum"] is not None:
                # a signal whose exception never reached the loop (raised inside a
                # finaliser, a file's __del__ say, where Python prints and drops it): the
                # run ends here all the same
                raise Terminated(signals["signum"])
            t0 = time.perf_counter_ns()  # latency from here; decisions use frame.t_ns
            stats.frames += 1
            while self._link_events:
                up = self._link_events.popleft()
                self.decider.reset()
                self._record("status", {"event": "link", "connected": up})
                if up:
                    self.log("robot link back: waiting for a fresh gesture")
                else:
                    self._moving = False
                    self.log("robot link lost: motion stopped, reconnecting")
            self._robot_status_changed()
            age = None
            stamp = getattr(frame, "stamp_ns", None)
            if stamp is not None:
                age = time.time_ns() - int(stamp)
                stats.add_frame_age(age)
            tf = frame.t_ns
            dt = 1 / 30 if prev_t is None else min(max((tf - prev_t) / 1e9, 1e-3), 0.5)
            prev_t = tf
            problem = _frame_problem(frame.image, first_shape)
            x = win = None
            if problem is None:
                try:
                    win = self.window.apply(frame.image)
                    x = win.ravel()
                except ValueError as exc:
                    if first_shape is None:
                        # the first well-formed frame, and the model's rectangle lies
                        # outside it: every frame of this source is that size (others are
                        # malformed), so no frame will ever fit -- end the run, robot stopped
                        H, W = frame.image.shape[:2]
                        self._fault = (f"the model's window does not fit the frames of "
                                       f"{getattr(source, 'name', type(source).__name__)} "
                                       f"({W} x {H} pixels): "
                                       f"{str(exc).replace('Window rect=', 'rect=')}"
                                       .rstrip("."))
                        self.log(f"{self._fault}; stopping the robot")
                        return
                    problem = str(exc)
            if problem is not None:
                stats.malformed += 1
                if stats.malformed <= 3 or stats.malformed % 100 == 0:
                    self.log(f"frame {frame.index} skipped: {problem} "
                             f"({stats.malformed} malformed so far)")
                d = self.decider.reject(tf, "malformed frame")
                d.index = frame.index
                self._record_commands(self._act_timed(d, dt))
                self._record("frame", frame, None)
                self._record("decision", d, self.phase, age)
                if self._fault is not None or self._done(frame):
                    return
                continue
            if first_shape is None:
                first_shape = frame.image.shape
            t1 = time.perf_counter_ns()
            d = self.decider.decide(x, tf)
            d.index = frame.index
            t2 = time.perf_counter_ns()
            deferred = self._act_timed(d, dt)
            t3 = time.perf_counter_ns()
            self._record_commands(deferred)
            stats.processed += 1
            stats.rejected += int(not d.recognised)
            lat = {"preprocess": t1 - t0, "classify": t2 - t1, "command": t3 - t2,
                   "total": t3 - t0}
            d.latency_ns = lat
            stats.add_latency(lat)
            self._record("frame", frame, win)
            self._record("decision", d, self.phase, age)
            if self._fault is not None:
                return
            if (self.centring is not None and d.active is None
                    and frame.index % max(self.centring_every, 1) == 0):
                cue = self.centring.search(frame.image)
                if self.cue is None or cue.text != self.cue.text:
                    self.log(f"centring: {cue.text}" + ("\a" if self.beep and not cue.centred
                                                        else ""))
                self.cue = cue
            if self.teacher is not None:
                self.teacher.frame(frame, win, d)
                ready = self.teacher.poll()
                if ready is not None:
                    self._swap_refit(ready)
                if self._fault is not None:
                    return
            if self.view is not None:
                self.view.update(frame.image, self, d, age_ns=age, window=win)
            if self.on_frame is not None and self.on_frame(self, frame, d):
                stats.end_reason = stats.end_reason or "the scenario ended"
                return
            if self._done(frame):
                return

    # -- swapping the model ------------------------------------------------------------------
    def swap_model(self, model, calibration, info=None, *, load=None):
        """Decide with another model from the next frame on; the robot stopped for it.

        Call it from the loop's thread (``on_frame``, or the teacher's poll, which the loop
        runs), or before :meth:`run`.  In order: a stop is sent (and while the swap lasts,
        every command is a stop); ``load()``, when given, is called to make ``(model,
        calibration, info)`` (so that a model file is read and verified while the robot
        stands); the decider's model, channel names and calibration are replaced at once
        (:meth:`Decider.swap_model`: checked first, all or nothing) and its history
        forgotten; the swap is logged, counted in ``stats.swaps`` and recorded as
        ``{"event": "model swap", ...}`` with ``info``.

        Parameters
        ----------
        model : HandCameraClassifier or None
            The new model (None with ``load``).
        calibration : Calibration or None
            Its calibration (made for it), or None for no rejection by distance.
        info : dict, optional
            JSON values to log and record with the swap (a model file, scores).
        load : callable, optional
            ``load() -> (model, calibration, info)``, called after the stop.

        Returns
        -------
        bool
            Whether the model was swapped: False when ``load`` or the decider refused it
            (logged; the old model goes on, its history forgotten).
        """
        t_stop = time.time_ns()
        self._swapping = True
        try:
            self._send(STOP, None)  # the robot stands before anything of the new model
            old_key = self._key(self.decider.model)
            try:
                if load is not None:
                    model, calibration, info = load()
                self.decider.swap_model(model, calibration)
            except (OSError, ValueError) as exc:
                self.decider.reset()
                self.log(f"model swap refused ({exc}); going on with the old model")
                self._record("status", {"event": "model swap refused", "reason": str(exc)})
                return False
            self.stats.swaps += 1
            info = dict(info or {})
            event = {"event": "model swap", **info, "model_key": self._key(model),
                     "previous_model_key": old_key,
                     "channels": list(self.decider.channel_names),
                     "stop_ns": t_stop, "swapped_ns": time.time_ns()}
            self.log(f"model swapped{' to ' + str(info['model_file']) if 'model_file' in info else ''}"
                     f" (robot stopped; {len(event['channels'])} channels"
                     + (f", score {info['score']:.3f} vs {info['previous_score']:.3f}"
                        if "score" in info and "previous_score" in info else "") + ")")
            self._record("status", event)
            return True
        finally:
            self._swapping = False

    @staticmethod
    def _key(model):
        try:
            return model_key(model)
        except Exception:  # noqa: BLE001 - a stand-in model without reference vectors
            return None

    def _swap_refit(self, result):
        """Swap in the teacher's accepted refit: stop, load and verify its file, swap."""
        def load():
            swap = self.teacher.load_swap(result)
            return swap.model, swap.calibration, swap.info

        self.swap_model(None, None, load=load)

    def source_dropped_now(self):
        """Frames the source has dropped so far (latest frame only; 0 for most sources)."""
        return int(getattr(self.source, "dropped", 0) or 0)

    def _robot_status_changed(self):
        status = getattr(self.robot, "status", None)
        if status is not None and status != self._robot_status:
            self._robot_status = status
            self._record("status", {"event": "robot status", "status": status})

    def _grasp_action(self, obj, pose):
        ok = self.robot.grasp(obj, pose)
        self._record("action", {"type": "grasp", "object": obj, "pose": pose.to_dict()},
                     bool(ok) if ok is not None else True)

    def _release_action(self):
        ok = self.robot.release()
        self._record("action", {"type": "release"}, bool(ok) if ok is not None else True)

    def _done(self, frame):
        if self.max_frames is not None and self.stats.frames >= self.max_frames:
            self.stats.end_reason = f"max_frames={self.max_frames} reached"
            return True
        return False

    # -- acting on a decision ----------------------------------------------------------
    def _act(self, d, dt):
        if self.phase == "guide":
            obj = d.object
            if obj is not None and self.grasp_config is not None:
                self._stop_if_moving()
                self._grasp(obj)
                return
            g = d.gesture
            if g is None:
                self._stop_if_moving()
                return
            twist = self.controller.command(g, dt)
            if twist.is_zero:
                self._stop_if_moving()
            else:
                self.stats.gestures_commanded[g] += 1
                self._send(twist, dt)
        elif self.phase == "judge":
            if d.recognised and d.kind == "object" and d.stability:
                self._judged.append(d.stability)
                self._judged_objects.append(d.label)
            self._judge_wait += 1
            if len(self._judged) >= self.judge_frames or self._judge_wait >= 4 * self.judge_frames:
                self._judge()
        # phase "hold": the object is held; no motion until the loop ends

    def _bounded(self, pose):
        """``pose`` cut to the workspace from the tool's position (the controller's)."""
        clamp = getattr(self.controller, "clamp_grasp", None)
        if clamp is None:
            return pose
        bounded, cut = clamp(pose)
        if cut:
            self.log(f"grasp pose {pose} cut to the workspace: {bounded}")
        return bounded

    def _grasp(self, obj):
        self.grasp_object = obj
        self.grasp_pose = self.grasp_config.pose(obj)
        self.log(f"object {obj}: grasping with {self.grasp_pose}")
        self._grasp_action(obj, self._bounded(self.grasp_pose))
        self.stats.grasps += 1
        self.phase = "judge"
        self._judged, self._judged_objects, self._judge_wait = [], [], 0
        self._attempt_regrasps = 0
        self.decider.reset()

    def request_grasp(self):
        """Grasp now, with the ``"default"`` pose, where the object is not known yet.

        For a robot whose camera recognises objects only in the grip (the simulated
        scenario): the object is then identified on the frames after closing, and a
        re-grasp uses the identified object's pose.
        """
        if self.phase != "guide" or self.grasp_config is None:
            return False
        self._stop_if_moving()
        self._grasp("default")
        self.grasp_object = None
        return True

    def _judge(self):
        votes = Counter(self._judged)
        stability = votes.most_common(1)[0][0] if votes else ""
        objects = Counter(self._judged_objects)
        seen = objects.most_common(1)[0][0] if objects else ""
        self.stats.add_judgement(stability, seen)
        if seen and self.grasp_object is None:  # identified in the grip: its pose from now on
            self.grasp_object = seen
            self.grasp_pose = self.grasp_config.pose(seen)
        action = self.policy.decide(stability, self._attempt_regrasps)
        self.log(f"grasp of {self.grasp_object}: {stability or 'not recognised'} -> {action}")
        if action == "accept":
            self.stats.outcome = "accept"
            self.phase = "hold"
        elif action == "regrasp":
            self.stats.regrasps += 1
            self._attempt_regrasps += 1
            self._release_action()
            self._grasp_action(self.grasp_object, self._bounded(self.grasp_pose))
            self.stats.grasps += 1
            self._judged, self._judged_objects, self._judge_wait = [], [], 0
            self.decider.reset()
        else:
            self.stats.outcome = "abort"
            self._release_action()
            self.phase = "guide"
            self._attempt_regrasps = 0
            self.decider.reset()
