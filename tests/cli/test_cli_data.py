"""`vplnet data mix`: LSA16 handshapes + COIL-100 objects into one labelled set.

The objects come from ``coil_six`` (tests/conftest.py: COIL-100 objects 2..7, the shared
images): the command reads and checks every image of its inputs before it keeps the
classes asked for, and objects 2 and 7 are all these tests mix."""

from vplnet.cli import main
from vplnet.data import load_image_set


def test_data_mix_writes_a_readable_mixed_set(lsa16_dir, coil_six, tmp_path, capsys):
    out = tmp_path / "mixed"
    code = main(["data", "mix", "--gestures", str(lsa16_dir),
                 "--gesture-columns", "gesture=class_name,group=subject",
                 "--gesture-classes", "five,fist", "--objects", str(coil_six),
                 "--object-columns", "object=object", "--object-classes", "2,7",
                 "--per-class", "4", "--seed", "3", "--out", str(out)])
    assert code == 0
    assert "16 windows: 8 gestures (2 classes), 8 objects (2 classes" in capsys.readouterr().out
    mixed = load_image_set(out)
    assert mixed.class_counts()["gesture"] == {"fist": 4, "five": 4}
    assert mixed.class_counts()["object"] == {"2": 4, "7": 4}


def test_data_mix_bad_usage(lsa16_dir, tmp_path, capsys):
    assert main(["data", "mix", "--out", str(tmp_path / "o")]) == 2
    assert "give --gestures DIR and/or --objects DIR" in capsys.readouterr().err
    assert main(["data", "mix", "--gestures", str(lsa16_dir), "--gesture-columns",
                 "gesture=class_name", "--gesture-classes", "five,nope",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--gesture-classes: ['nope'] not in" in err and "Traceback" not in err
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("x")
    assert main(["data", "mix", "--gestures", str(lsa16_dir), "--gesture-columns",
                 "gesture=class_name", "--gesture-classes", "five",
                 "--out", str(tmp_path / "full")]) == 2  # an output refused for its place
    assert "folder is not empty" in capsys.readouterr().err


def test_data_mix_groups_objects_by_view_ranges(lsa16_dir, coil_six, tmp_path, capsys):
    from vplnet.data import load_image_set

    out = tmp_path / "mix"
    assert main(["data", "mix", "--gestures", str(lsa16_dir), "--gesture-columns",
                 "gesture=class_name,group=subject", "--gesture-classes", "five,four",
                 "--objects", str(coil_six), "--object-columns",
                 "object=object,pose=angle_deg", "--object-classes", "2,7",
                 "--object-group-by-views", "4", "--out", str(out)]) == 0
    s = load_image_set(out)
    obj = s.targets[:, 1] != ""
    assert set(s.groups[obj]) == {"views 1/4", "views 2/4", "views 3/4", "views 4/4"}
    # object 2's 72 views, 5 degrees apart: views 1/4 are 0-85 degrees
    first = obj & (s.groups == "views 1/4") & (s.targets[:, 1] == "2")
    assert s.poses[first].min() == 0 and s.poses[first].max() == 85
    assert set(s.groups[~obj]) == {f"{v}" for v in range(1, 11)}
    assert main(["data", "mix", "--objects", str(coil_six), "--object-columns",
                 "object=object", "--object-classes", "2", "--object-group-by-views", "1",
                 "--out", str(tmp_path / "bad")]) == 2
    assert "n_groups=1 should be an integer >= 2" in capsys.readouterr().err
