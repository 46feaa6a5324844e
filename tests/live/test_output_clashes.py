"""The outputs of one ``vplnet live`` run against each other and against its inputs
(issue 22, items 9, 10 and 20): two outputs that are one new file, an output inside the
rosbag2 folder or the frame folder being read.  Each is refused with one line naming both
options, exit 2, before any output is opened: nothing is created, every input byte for
byte as it was."""

import json

import numpy as np
import pytest
from hostile import tree_hash
from PIL import Image

from vplnet.cli import main
from vplnet.data import Window, encode_compressed_image
from vplnet.io import save_model

pytest.importorskip("mcap_ros2")
from ros_bags import COMPRESSED_TYPE, write_bag  # noqa: E402 (needs mcap_ros2)

T0 = 1_700_000_000_000_000_000
MS = 1_000_000


@pytest.fixture
def world(tmp_path, trained, held_out):
    """The model M (with its calibration beside it), a frame folder F of 4 PNGs and a
    rosbag2 folder B holding one .mcap file of the same 4 frames."""
    m = tmp_path / "hands.npz"
    save_model(trained["model"], m, window=Window())
    trained["calibration"].save(tmp_path / "hands.live.json")
    frames = held_out["gesture:right"][:4]
    f = tmp_path / "frames"
    f.mkdir()
    for i, frame in enumerate(frames):
        Image.fromarray(np.asarray(frame, np.uint8)).save(f / f"f{i}.png")
    b = tmp_path / "bagdir"
    b.mkdir()
    write_bag(b / "bagdir_0.mcap",
              [("/hand/image/compressed", COMPRESSED_TYPE,
                encode_compressed_image(fr, format="png", stamp_ns=T0 + i * 20 * MS),
                T0 + i * 20 * MS) for i, fr in enumerate(frames)], chunk_size=4096)
    return {"M": m, "F": f, "B": b, "BAG": b / "bagdir_0.mcap", "tmp": tmp_path}


FOLDER = ["live", "{M}", "--source", "folder:{F}"]
BAG = ["live", "{M}", "--source", "mcap:{B}", "--as-fast-as-possible"]

CASES = {
    # item 9: two outputs that are one new file
    "stats and record one new file": (
        [*FOLDER, "--robot", "jsonl:{tmp}/c.jsonl", "--stats-json", "{tmp}/X",
         "--record", "{tmp}/X"],
        "--record {tmp}/X is also --stats-json {tmp}/X; two outputs of one run cannot be "
        "one file"),
    "robot and stats one new file": (
        [*FOLDER, "--robot", "jsonl:{tmp}/X", "--stats-json", "{tmp}/X"],
        "--stats-json {tmp}/X is also --robot jsonl: {tmp}/X"),
    # item 20: the robot's file was created before the recorder refused it in API words
    "robot and record one new file": (
        [*FOLDER, "--robot", "jsonl:{tmp}/X", "--record", "{tmp}/X"],
        "--record {tmp}/X is also --robot jsonl: {tmp}/X"),
    "one new file through a dangling link": (
        [*FOLDER, "--robot", "jsonl:{tmp}/link", "--stats-json", "{tmp}/X"],
        "--stats-json {tmp}/X is also --robot jsonl: {tmp}/link"),
    "an output inside another": (
        [*FOLDER, "--robot", "jsonl:{tmp}/X/c.jsonl", "--stats-json", "{tmp}/X"],
        "--robot jsonl: {tmp}/X/c.jsonl lies inside --stats-json {tmp}/X"),
    # item 10: an output inside an input folder, or an input file
    "record inside the rosbag2 folder": (
        [*BAG, "--robot", "jsonl:{tmp}/c.jsonl", "--record", "{B}/run2.mcap"],
        "--record {B}/run2.mcap lies inside --source {B}; refusing to write into an input "
        "folder"),
    "stats inside the rosbag2 folder": (
        [*BAG, "--robot", "jsonl:{tmp}/c.jsonl", "--stats-json", "{B}/stats.json"],
        "--stats-json {B}/stats.json lies inside --source {B}"),
    "robot inside the rosbag2 folder": (
        [*BAG, "--robot", "jsonl:{B}/c.jsonl"],
        "--robot jsonl: {B}/c.jsonl lies inside --source {B}"),
    "robot over the bag file": (
        ["live", "{M}", "--source", "mcap:{BAG}:/hand/image/compressed", "--robot",
         "jsonl:{BAG}"],
        "--robot jsonl: {BAG} is --source {BAG}"),
    "record inside the frame folder": (
        [*FOLDER, "--robot", "jsonl:{tmp}/c.jsonl", "--record", "{F}/zzz.png"],
        "--record {F}/zzz.png lies inside --source {F}"),
    "robot inside the frame folder": (
        [*FOLDER, "--robot", "jsonl:{F}/c.jsonl"],
        "--robot jsonl: {F}/c.jsonl lies inside --source {F}"),
    "stats inside the frame folder": (
        [*FOLDER, "--robot", "jsonl:{tmp}/c.jsonl", "--stats-json", "{F}/s.json"],
        "--stats-json {F}/s.json lies inside --source {F}"),
}


def _fill(text, world):
    return text.format(**{k: str(v) for k, v in world.items()})


@pytest.mark.parametrize("case", list(CASES))
def test_a_clash_is_refused_in_one_line_before_any_output_is_opened(world, case, capsys):
    argv, message = CASES[case]
    argv = [_fill(a, world) for a in argv]
    (world["tmp"] / "link").symlink_to(world["tmp"] / "X")  # dangling: X does not exist
    before = tree_hash(world["tmp"])
    rc = main(argv)
    err = capsys.readouterr().err
    assert tree_hash(world["tmp"]) == before, f"{case}: something was written ({err})"
    assert rc == 2, err
    assert _fill(message, world) in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "overwrite=True" not in err


def test_outputs_beside_the_inputs_are_written(world, capsys):
    """The ordinary run: every output next to the rosbag2 folder and the model."""
    tmp = world["tmp"]
    rc = main(["live", str(world["M"]), "--source", f"mcap:{world['B']}",
               "--as-fast-as-possible", "--robot", f"jsonl:{tmp}/c.jsonl", "--stats-json",
               f"{tmp}/s.json", "--record", f"{tmp}/run.mcap"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert json.loads((tmp / "s.json").read_text())
    assert (tmp / "c.jsonl").read_text() and (tmp / "run.mcap").stat().st_size
    assert sorted(p.name for p in world["B"].iterdir()) == ["bagdir_0.mcap"]
    assert main(["data", "topics", str(world["B"])]) == 0  # the bag still reads
