"""The live loop: hand-camera frames to end-effector commands.

Frame sources (:class:`CameraSource`, :class:`VideoSource`, :class:`FolderSource`,
:class:`ArraySource`; the simulator's camera in :mod:`vplnet.live._sim`) deliver frames; the
model's :class:`~vplnet.data.Window` cuts each exactly as in training; a :class:`Decider`
recognises, rejects what the model does not know (a novelty score above, or a margin below,
what a :class:`Calibration` learnt out of fold on the training windows) and smooths (k of n
frames, dead-man timer); a :class:`MotionController` turns the active gesture into a
tool-frame :class:`Twist` within a speed limit and a :class:`Workspace`; a
:class:`GraspConfig` and a :class:`StabilityPolicy` handle objects and grasps; a
:class:`Robot` (:class:`JsonlRobot`, :class:`RosRobot`) carries the commands and always
stops on exit; :class:`CentringSearch` tells the user where to move the hand; a
:class:`LiveView` shows it all in the browser (with :class:`Controls`: buttons for
collecting and teaching); :class:`LiveLoop` ties it together (and
raises :class:`LiveLoopError`, after the final stop, when one of its threads failed).
Calibrations are found and saved beside a model file by :func:`load_calibration` and
:func:`calibrate_and_save` (:func:`calibration_file` says where).
ROS image topics (:class:`RosImageSource`, latest frame only) and ROS 2 bags
(:class:`McapSource`) are sources too (:func:`open_source` takes every spec); a
:class:`McapRecorder` records a run (frames, windows, decisions, commands, status) as a
ROS 2 bag that :class:`McapSource` replays.
Teaching while running: a :class:`Teacher` labels the loop's frames into a set, refits in a
background process (:func:`refit_on_set`) and hands the loop a model that is not worse,
which :meth:`LiveLoop.swap_model` swaps in with the robot stopped.
Collecting a set: a :class:`Collector` shows the frames in the view and appends every
N-th frame to a set while a class button is held (``vplnet collect``).
``vplnet live`` and ``vplnet collect`` are the command lines.
"""

from vplnet.live._centring import CentringCue, CentringSearch
from vplnet.live._collect import CollectError, Collector, CollectStats
from vplnet.live._commands import (
    GESTURE_DIRECTIONS,
    GraspConfig,
    GraspPose,
    MotionController,
    StabilityPolicy,
    Twist,
    Workspace,
)
from vplnet.live._decision import (
    Calibration,
    Decider,
    Decision,
    calibrate,
    calibrate_and_save,
    calibration_file,
    calibration_from_values,
    calibration_path,
    load_calibration,
    nearest_reference_distance,
)
from vplnet.live._loop import LiveLoop, LiveLoopError
from vplnet.live._recorder import RECORDING_TOPICS, McapRecorder, RecorderError
from vplnet.live._refit import RefitResult, refit_on_set, teach_model_path
from vplnet.live._robots import (
    JsonlRobot,
    Robot,
    RobotConnectionError,
    RosRobot,
    open_robot,
)
from vplnet.live._ros_source import (
    FRAMES_TOPIC,
    FrameTimeoutError,
    McapSource,
    RosImageSource,
    open_source,
)
from vplnet.live._sources import (
    ArraySource,
    CameraSource,
    FolderSource,
    Frame,
    FrameSource,
    VideoSource,
)
from vplnet.live._stats import LoopStats
from vplnet.live._teach import ModelSwap, Teacher
from vplnet.live._teach_view import TeachControls, open_teaching
from vplnet.live._view import Controls, LiveView

__all__ = [
    "ArraySource", "Calibration", "CameraSource", "CentringCue", "CentringSearch",
    "CollectError", "CollectStats", "Collector", "Controls", "Decider", "Decision",
    "FRAMES_TOPIC", "FolderSource", "Frame", "FrameSource", "FrameTimeoutError",
    "GESTURE_DIRECTIONS", "GraspConfig", "GraspPose", "JsonlRobot", "LiveLoop", "LiveLoopError",
    "LiveView", "LoopStats", "McapRecorder", "McapSource", "ModelSwap", "MotionController",
    "RECORDING_TOPICS", "RecorderError", "RefitResult", "Robot", "RobotConnectionError",
    "RosImageSource", "RosRobot", "StabilityPolicy", "TeachControls", "Teacher", "Twist",
    "VideoSource", "Workspace", "calibrate", "calibrate_and_save", "calibration_file",
    "calibration_from_values", "calibration_path", "load_calibration",
    "nearest_reference_distance", "open_robot", "open_source", "open_teaching", "refit_on_set",
    "teach_model_path"
]
