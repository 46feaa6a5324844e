"""The closed-loop ``approach`` scenario on the simulated hand camera.

Per episode: a part (cube, bolt, bar, nut or rhomb, drawn at random) lies on the table off
centre (3-6 cm in both x and y, random signs); the hand starts above the table centre at the
gesture height. A scripted **instructor** sees where the hand is and holds a gesture under
the camera that points towards the part -- along the axis with the larger error:
*left*/*right* across, *come*/*away* along -- re-judging every ``reaction`` frames (a
human's reaction time) and presenting the hand afresh each time (a new draw of the
simulator's pose variation: position, turn, scale); it withdraws the hand when the hand is
within ``tol`` of the part. The system sees only the hand-camera frames: the loop recognises
the gestures and moves the hand (:class:`~vplnet.live._sim.SimRobot`); when the instructor
has withdrawn and the hand has stood still for ``settle`` frames, the robot grasps (lower,
close: the picture, then lift and shake -- the simulator's grasp episode), the loop
identifies the part and judges the stability on the frames of the closed grip, and accepts,
re-grasps (the robot re-centring on the part) or aborts.

An episode **succeeds** when a grasp is accepted and the part is truly held (the episode's
outcome is stable or semi-stable) within ``time_limit`` simulated seconds.  Over all
episodes the scenario reports the success rate, the mean simulated time to success, motions
in a wrong direction (an executed motion while the instructor showed another gesture),
motions while no gesture was shown, the object identification rate and the re-grasps that
turned an unstable (or semi-stable) grasp into a stable one.

The part is **identified** in an episode when every grasp of it that the loop judged (each
one's identification is the majority over the frames of its closed grip) named the part
that lies on the table, and at least one grasp was judged: an episode whose first grasp
said ``bolt`` and whose re-grasp said ``bar`` is not identified, whichever was right, nor is
one without a judged grasp.  Beside this rate the report counts the judged grasps that
named the true part (:func:`part_identified`).

The model is trained for the scenario on simulated frames (:func:`train_scenario_model`):
the simulator's image set (gestures, grasps with their outcome labels) plus views of the
table *without* the instructor's hand, labelled as the gesture class ``none`` (a trained
"nothing shown" class, which the decider never turns into motion); windows are
z-scored (the sim's lighting varies), and the rejection thresholds are calibrated
out-of-fold.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from sklearn.base import clone

from vplnet.data import Window, load_image_set
from vplnet.nets import HandCameraClassifier
from vplnet.sim import GESTURE_HEIGHT, OBJECTS, HandCameraScene, generate_set, parse_conditions

from ._commands import GraspConfig, MotionController, StabilityPolicy, Workspace
from ._decision import Decider, calibrate
from ._loop import LiveLoop
from ._sim import CAMERA_NOISE_SD, TOOL_TO_WORLD, SimRobot, SimSource, camera_noise

__all__ = ["ApproachInstructor", "ScenarioReport", "part_identified", "run_approach",
           "train_scenario_model"]

GESTURE_TO_WORLD = {"right": (1, 0), "left": (-1, 0), "away": (0, 1), "come": (0, -1)}


def _none_views(scene, n, rng, window, noise_rng):
    names = list(OBJECTS)
    rows = []
    for i in range(n):
        scene.reset()
        scene.jitter_lights(rng)
        if i % 4:  # three in four views show a part somewhere below
            scene.place_object(names[i % len(names)], float(rng.uniform(-0.07, 0.07)),
                               float(rng.uniform(-0.07, 0.07)), float(rng.uniform(0, 360)))
        scene.set_base(float(rng.uniform(-0.03, 0.03)), float(rng.uniform(-0.03, 0.03)),
                       GESTURE_HEIGHT + float(rng.normal(0, 0.005)))
        rows.append(window.apply(camera_noise(scene.render(), CAMERA_NOISE_SD,
                                              noise_rng)).ravel())
    return np.stack(rows)


def _noisy_windows(data, window, rng):
    """The set's windows, each picture with the scenario camera's noise first (the frames
    the loop sees carry it: HOG's block normalisation turns it into full-strength
    gradients on the flat table, so a model trained on noise-free renders found the grip
    frames unlike its training; measured in docs/sim.md, "The approach scenario")."""
    from PIL import Image

    X = np.empty((len(data.paths), window.n_features), dtype=np.float32)
    for i, path in enumerate(data.paths):
        with Image.open(path) as im:
            img = np.asarray(im.convert("RGB"))
        X[i] = window.apply(camera_noise(img, CAMERA_NOISE_SD, rng)).ravel()
    return X


def train_scenario_model(*, n_gestures=360, n_grasps=60, n_none=60, seed=0, size=(162, 118),
                         log=None, estimator=None, train_conditions=None):
    """Train and calibrate a HandCameraClassifier on simulated frames for the scenario.

    ``estimator`` (unfitted, cloned) is the classifier to train; default
    ``HandCameraClassifier(12, 8, 20, random_state=seed)``, the paper's.
    ``train_conditions`` (a list of condition specs, as
    :func:`~vplnet.sim.parse_conditions` reads them; default the paper's only): the
    gestures, grasps and views without a hand are rendered in each in turn, shared out
    evenly, so the model and its calibration have seen those lights and backgrounds
    (domain randomisation; every set of a spec is one :func:`~vplnet.sim.generate_set`).

    Returns
    -------
    model, window, calibration
    """
    log = log or (lambda msg: None)
    specs = list(train_conditions) if train_conditions else [None]
    window = Window(normalize="zscore")
    t = time.perf_counter()
    for name, n, least in (("n_gestures", n_gestures, 6), ("n_grasps", n_grasps, 5)):
        part = n // len(specs)
        if 0 < part < least or (part == 0 and n):
            raise ValueError(f"{name}={n} over {len(specs)} train_conditions gives {part} "
                             f"or {part + 1} a condition; each needs 0 or at least {least}")
    Xs, Ys = [], []
    for i, spec in enumerate(specs):
        def share(n, i=i):  # spec i's part of n
            return n // len(specs) + (i < n % len(specs))

        def key(k, i=i):  # the noise's seeds (the first spec's as with one: the same set)
            return [seed, k] if i == 0 else [seed, k, i]

        cond = None if spec is None else parse_conditions(spec)
        with tempfile.TemporaryDirectory(prefix="vplnet-approach-") as tmp:
            # the stability channels learn the physical outcome of lifting and shaking:
            # what the re-grasp decision must foresee, and what an episode's success is
            # judged by
            generate_set(Path(tmp) / "set", share(n_gestures), share(n_grasps),
                         seed=seed if i == 0 else seed + 1000 * i, size=size,
                         conditions=cond)
            data = load_image_set(Path(tmp) / "set", columns={"stability": "outcome"})
            Xs.append(_noisy_windows(data, window, np.random.default_rng(key(2))))
            Ys.append(np.asarray(data.targets, dtype=object))
        with HandCameraScene(*size, **({} if cond is None else {"conditions": cond})) as scene:
            Xn = _none_views(scene, share(n_none), np.random.default_rng(key(1)), window,
                             np.random.default_rng(key(3)))
        Xs.append(Xn)
        Ys.append(np.array([["none", "", ""]] * len(Xn), dtype=object))
    X = np.vstack(Xs).astype(np.float32)
    Y = np.vstack(Ys)
    if estimator is None:
        estimator = HandCameraClassifier(12, 8, 20, random_state=seed)
    model = clone(estimator).fit(X, Y)
    cal = calibrate(model, X, Y)
    where = "" if specs == [None] else f" in {len(specs)} conditions"
    log(f"scenario model: {len(X)} simulated windows ({n_gestures} gestures, {n_grasps} "
        f"grasps, {n_none} without a hand{where}) in {time.perf_counter() - t:.1f} s")
    return model, window, cal


def _conditions_name(conditions):
    """The conditions' name for a report: the text as given, ``"paper"`` for the default."""
    if conditions is None or conditions == "":
        return "paper"
    if isinstance(conditions, str):
        return conditions.strip()
    c = parse_conditions(conditions).to_dict()
    return ",".join(f"{k}={v}" for k, v in c.items())


def part_identified(part, identified):
    """Whether an episode identified its part: ``identified`` (the object named by each
    judged grasp, in order; ``""`` where none was recognised) is not empty and every entry
    is ``part``."""
    return bool(identified) and all(seen == part for seen in identified)


class ApproachInstructor:
    """The scripted instructor of one episode, called before every frame (see the module)."""

    def __init__(self, scene, robot, target, rng, *, tol=0.006, reaction=4, settle=10,
                 time_limit=30.0, instructor=0):
        self.scene, self.robot, self.target, self.rng = scene, robot, np.asarray(target), rng
        self.tol, self.reaction, self.settle = tol, reaction, settle
        self.time_limit, self.instructor = time_limit, instructor
        self.shown = None  # the gesture held now
        self._pose = None
        self.loop = None
        self.grasped = False
        self.still = 0
        self.shown_log = []  # per frame: the gesture shown
        self.reason = None
        self.t_end = None
        self._noise = np.random.default_rng(rng.integers(2**31))

    def wanted(self):
        x, y = self.scene.base[:2]
        ex, ey = self.target[0] - x, self.target[1] - y
        if max(abs(ex), abs(ey)) <= self.tol:
            return None
        if abs(ex) >= abs(ey):
            return "right" if ex > 0 else "left"
        return "away" if ey > 0 else "come"

    def __call__(self, k, t_s):
        loop = self.loop
        if loop.phase == "hold" or (loop.stats.outcome == "abort"):
            self.reason = f"episode over: {loop.stats.outcome}"
            self.t_end = t_s
            return False
        if t_s > self.time_limit:
            self.reason = f"episode over: time limit {self.time_limit:g} s"
            self.t_end = t_s
            return False
        self.robot.frame_k = k
        if self.grasped:  # the frames of the closed grip (the source adds the camera noise)
            self.shown_log.append(None)
            return self.robot.last_image
        if k % self.reaction == 0:  # re-judged, and the hand presented afresh: a person
            self.shown = self.wanted()  # does not hold one pose still for seconds
            self._pose = None
        if self.shown is None:
            self.scene.hide_instructor()
            self.still = self.still + 1 if not loop._moving else 0
            if self.still >= self.settle:
                self.grasped = loop.request_grasp()
        else:
            self.still = 0
            if self._pose is None:
                self._pose = self.scene.show_gesture(self.shown, self.rng,
                                                     instructor=self.instructor)
            else:
                self.scene.show_gesture(self.shown, pose=self._pose)
        self.shown_log.append(self.shown)
        return None


@dataclass
class ScenarioReport:
    """What N episodes of the approach scenario gave (see the module notes)."""

    episodes: list = field(default_factory=list)
    conditions: str = "paper"  # the scene's conditions, as given (see run_approach)

    @property
    def n(self):
        return len(self.episodes)

    def rate(self, key):
        return float(np.mean([e[key] for e in self.episodes])) if self.episodes else math.nan

    def total(self, key):
        return int(sum(e[key] for e in self.episodes))

    def summary(self):
        ok = [e["time_s"] for e in self.episodes if e["success"]]
        return {
            "conditions": self.conditions,
            "episodes": self.n,
            "success_rate": self.rate("success"),
            "mean_time_s": float(np.mean(ok)) if ok else math.nan,
            "motions": self.total("motions"),
            "motions_wrong_direction": self.total("wrong_direction"),
            "motions_without_gesture": self.total("without_gesture"),
            "object_identified_rate": self.rate("object_ok"),
            "grasps_judged": sum(len(e["identified"]) for e in self.episodes),
            "grasps_identified": sum(part_identified(e["object"], [seen])
                                     for e in self.episodes for seen in e["identified"]),
            "grasps": self.total("grasps"),
            "regrasps": self.total("regrasps"),
            "regrasps_unstable_to_stable": self.total("regrasp_fixed"),
            "final_error_mm_median": float(np.median([e["final_error_mm"]
                                                      for e in self.episodes])),
        }

    def text(self):
        """The summary as the lines ``vplnet live --scenario`` prints, with the goals."""
        s = self.summary()
        identified = (f"{100 * s['object_identified_rate']:.0f} % of episodes (every judged "
                      f"grasp named the part; {s['grasps_identified']} of "
                      f"{s['grasps_judged']} grasps)")
        rows = [
            ("success rate", f"{100 * s['success_rate']:.0f} %  (goal >= 90 %)"),
            ("mean time to success", f"{s['mean_time_s']:.2f} s (simulated)"),
            ("motions", f"{s['motions']}"),
            ("motions in a wrong direction", f"{s['motions_wrong_direction']}"),
            ("motions without a gesture", f"{s['motions_without_gesture']}  (goal 0)"),
            ("object identified", identified),
            ("grasps, re-grasps", f"{s['grasps']}, {s['regrasps']}"),
            ("re-grasps unstable -> stable", f"{s['regrasps_unstable_to_stable']}"),
            ("hand off the part at the grasp", f"{s['final_error_mm_median']:.1f} mm (median)"),
        ]
        return "\n".join(f"  {name:<33}{value}" for name, value in rows)


def run_approach(model, window, calibration, *, episodes=10, seed=0, view=None, log=None,
                 size=(162, 118), frame_period=1 / 30, time_limit=30.0, max_regrasps=2,
                 recorder=None, conditions=None):
    """Run the approach scenario; returns a :class:`ScenarioReport`.

    ``conditions`` (a :class:`~vplnet.sim.Conditions` or its text, as
    :func:`~vplnet.sim.parse_conditions` reads it: ``"dim"``, ``"checker,lights=2"``) are
    the background and light of the scene the episodes run in; default the paper's.  The
    model is whatever the caller trained (the scenario's own, :func:`train_scenario_model`,
    sees the paper's conditions only), so other conditions measure how it copes with a
    light or a table it has never seen.

    ``recorder`` (entered by the caller, e.g. a :class:`~vplnet.live.McapRecorder`) records
    every episode's loop into one recording -- the configuration once, each later
    episode's start as a ``"run"`` event, the frames on the simulated clock going on from
    episode to episode -- and after each episode an ``"episode"`` event with what it gave
    (the object, the target, success, time, motions, grasps, outcomes).
    """
    log = log or (lambda msg: None)
    rng = np.random.default_rng(seed)
    grasps = GraspConfig.from_dict({"default": {"descend": 0.0}})
    spec = None if conditions is None else parse_conditions(conditions)
    report = ScenarioReport(conditions=_conditions_name(conditions))
    names = list(OBJECTS)
    # the scene of the paper's conditions is built as before (HandCameraScene(*size))
    with HandCameraScene(*size, **({} if spec is None else {"conditions": spec})) as scene:
        robot = SimRobot(scene, rng=np.random.default_rng([seed, 7]))
        motions = []  # (frame, world displacement direction)
        orig = robot._send

        def send(twist, dt):
            if not twist.is_zero:
                motions.append((robot.frame_k, TOOL_TO_WORLD @ np.asarray(twist.linear)))
            return orig(twist, dt)

        robot._send = send
        with robot:
            for ep in range(episodes):
                name = names[int(rng.integers(len(names)))]
                target = rng.uniform(0.03, 0.06, 2) * rng.choice([-1, 1], 2)
                scene.reset()
                scene.place_object(name, float(target[0]), float(target[1]), 0.0)
                scene.set_base(0.0, 0.0, GESTURE_HEIGHT, 0.0)
                robot.new_episode()
                robot.outcomes = []
                motions.clear()
                inst = ApproachInstructor(scene, robot, target, rng, time_limit=time_limit,
                                          instructor=ep % 5)
                source = SimSource(scene, frame_period=frame_period, before_frame=inst,
                                   noise_sd=CAMERA_NOISE_SD, rng=inst._noise)
                ws = Workspace((-0.12, -0.12, GESTURE_HEIGHT - 0.002),
                               (0.12, 0.12, GESTURE_HEIGHT + 0.002))
                controller = MotionController(speed=0.03, speed_limit=0.05, workspace=ws,
                                              position=(0.0, 0.0, GESTURE_HEIGHT),
                                              rotation=TOOL_TO_WORLD)
                decider = Decider(model, calibration=calibration, k=3, n=5, deadman_s=0.5)
                loop = LiveLoop(window, source, robot, decider, controller,
                                grasp_config=grasps, judge_frames=5,
                                stability_policy=StabilityPolicy(
                                    accept=("stable", "semi-stable"), max_regrasps=max_regrasps),
                                view=view, log=None, recorder=recorder)
                inst.loop = loop
                stats = loop.run()
                outcomes = [o.label for o in robot.outcomes]
                wrong = without = 0
                for k, d in motions:
                    shown = inst.shown_log[k] if k < len(inst.shown_log) else None
                    if shown is None:
                        without += 1
                    else:
                        want = np.array(GESTURE_TO_WORLD[shown] + (0,), float)
                        if float(np.dot(d / (np.linalg.norm(d) or 1), want)) < 0.7:
                            wrong += 1
                first = robot.outcomes[0].params if robot.outcomes else None
                err_mm = (1000 * math.hypot(first["dx"], first["dy"]) if first else math.nan)
                success = stats.outcome == "accept" and bool(outcomes) and \
                    outcomes[-1] != "unstable"
                fixed = sum(1 for a, b in zip(outcomes, outcomes[1:])
                            if a != "stable" and b == "stable")
                e = {"object": name, "target_mm": [round(1000 * float(v), 1) for v in target],
                     "success": success, "time_s": inst.t_end if inst.t_end is not None
                     else source.t_s, "motions": len(motions), "wrong_direction": wrong,
                     "without_gesture": without,
                     "object_ok": part_identified(name, stats.objects),
                     "grasps": stats.grasps, "regrasps": stats.regrasps,
                     "regrasp_fixed": fixed, "outcomes": outcomes,
                     "judged": stats.stabilities, "identified": stats.objects,
                     "final_error_mm": err_mm, "end": inst.reason or stats.end_reason}
                report.episodes.append(e)
                if recorder is not None:
                    recorder.status({"event": "episode", "episode": ep + 1, **e})
                log(f"episode {ep + 1}/{episodes}: {name} at {e['target_mm']} mm: "
                    f"{'success' if success else 'failure'} in {e['time_s']:.1f} s; "
                    f"{len(motions)} motions ({wrong} wrong, {without} without gesture); "
                    f"hand {err_mm:.1f} mm off; grasps {outcomes}, judged {stats.stabilities}, "
                    f"identified {stats.objects}")
    return report
