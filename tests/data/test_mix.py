"""Mixing image sets: LSA16 handshapes as gestures plus COIL-100 objects, written and read back."""

import numpy as np
import pytest

from vplnet.data import Window, load_image_set, mix_image_sets, write_image_set


@pytest.fixture
def parts(lsa16_dir, coil100_a_dir):
    hands = load_image_set(lsa16_dir, columns={"gesture": "class_name", "group": "subject"},
                           verify=False)
    hands = hands.select(np.isin(hands.targets[:, 0], ["five", "fist"]))
    objects = load_image_set(coil100_a_dir, columns={"object": "object"}, verify=False)
    objects = objects.select(np.isin(objects.targets[:, 1], ["2", "7"]))
    return hands, objects


def test_mix_subsamples_per_class_with_a_seed(parts, seed):
    hands, objects = parts
    mixed = mix_image_sets([hands, objects], per_class=6, random_state=seed)
    counts = mixed.class_counts()
    assert counts["gesture"] == {"fist": 6, "five": 6}
    assert counts["object"] == {"2": 6, "7": 6}
    assert len(mixed) == 24
    # objects have no group in COIL: they get the part's name
    assert set(mixed.groups[mixed.targets[:, 1] != ""]) == {"set1"}
    assert set(mixed.groups[mixed.targets[:, 0] != ""]) <= {str(s) for s in range(1, 11)}
    again = mix_image_sets([hands, objects], per_class=6, random_state=seed)
    assert again.files.tolist() == mixed.files.tolist()
    other = mix_image_sets([hands, objects], per_class=6, random_state=seed + 1)
    assert other.files.tolist() != mixed.files.tolist()
    # without per_class, everything is kept
    assert len(mix_image_sets([hands, objects])) == len(hands) + len(objects)


@pytest.mark.parametrize("copy", [False, True])
def test_written_set_reads_back_identically(parts, tmp_path, copy):
    hands, objects = parts
    mixed = mix_image_sets([hands, objects], per_class=3, random_state=0)
    labels = write_image_set(mixed, tmp_path / "mixed", copy=copy)
    back = load_image_set(labels.parent)
    assert back.targets.tolist() == mixed.targets.tolist()
    assert back.groups.tolist() == mixed.groups.tolist()
    np.testing.assert_array_equal(back.windows(Window()), mixed.windows(Window()))
    if copy:
        assert len(list((tmp_path / "mixed" / "images").iterdir())) == len(mixed)
    assert not list((tmp_path / "mixed").glob(".labels-*"))  # no temp file left


def test_refuses_a_non_empty_folder_and_bad_arguments(parts, tmp_path):
    hands, _ = parts
    (tmp_path / "x.txt").write_text("keep me")
    with pytest.raises(ValueError, match="folder is not empty"):
        write_image_set(hands, tmp_path)
    assert (tmp_path / "x.txt").read_text() == "keep me"
    with pytest.raises(ValueError, match="per_class=0 should be a positive integer"):
        mix_image_sets([hands], per_class=0)
    with pytest.raises(ValueError, match="sets is empty"):
        mix_image_sets([])


def _listing(folder):
    return sorted((str(p.relative_to(folder)), p.read_bytes() if p.is_file() else None)
                  for p in folder.rglob("*"))


@pytest.mark.parametrize("fail_at", ["labels", "images"])
def test_a_failed_install_leaves_the_folder_as_it_was(tmp_path, monkeypatch, fail_at):
    """install_set_files (write_image_set's and bag_to_image_set's last step): when the
    labels cannot replace the old ones, or the new images cannot be renamed in, the old
    images and labels stay, the new images go back to where they were staged."""
    import os

    from vplnet.data._mix import install_set_files

    out = tmp_path / "set"
    (out / "images").mkdir(parents=True)
    (out / "images" / "old.png").write_bytes(b"old image")
    (out / "labels.csv").write_text("file,gesture\nimages/old.png,left\n")
    before = _listing(out)
    staged = out / ".images.new.tmp"
    staged.mkdir()
    (staged / "new.png").write_bytes(b"new image")
    real_replace, real_rename = os.replace, os.rename

    def replace(src, dst):
        if fail_at == "labels" and str(dst).endswith("labels.csv"):
            raise OSError("disk full")
        return real_replace(src, dst)

    def rename(src, dst):
        if fail_at == "images" and str(src) == str(staged):
            raise OSError("disk full")
        return real_rename(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(OSError, match="disk full"):
        install_set_files(out, {"labels.csv": "file,gesture\nimages/new.png,right\n"}, staged)
    monkeypatch.undo()
    assert (staged / "new.png").read_bytes() == b"new image"  # the caller removes it
    staged_files = {str(p.relative_to(out)) for p in staged.rglob("*")} | {staged.name}
    after = [e for e in _listing(out) if e[0].split("/")[0] not in staged_files]
    assert after == before
    # and it succeeds: the new images and labels in place, the old images gone, no leftovers
    labels = install_set_files(out, {"labels.csv": "file,gesture\nimages/new.png,right\n"}, staged)
    assert _listing(out) == [("images", None), ("images/new.png", b"new image"),
                             ("labels.csv", b"file,gesture\nimages/new.png,right\n")]
    assert labels == out / "labels.csv"


@pytest.mark.parametrize("new_window", ['{"fit": "stretch"}\n', None])
def test_a_window_file_is_installed_with_the_labels_or_not_at_all(tmp_path, monkeypatch,
                                                                  new_window):
    """A set's window.json is replaced (or, with None, removed) together with its
    labels.csv: when the labels cannot be replaced, the old window.json is back too."""
    import os

    from vplnet.data._mix import install_set_files

    out = tmp_path / "set"
    out.mkdir()
    (out / "labels.csv").write_text("old labels\n")
    (out / "window.json").write_text('{"fit": "letterbox"}\n')
    before = _listing(out)
    files = {"window.json": new_window, "labels.csv": "new labels\n"}
    real_replace = os.replace

    def replace(src, dst):
        if str(dst).endswith("labels.csv"):
            raise OSError("disk full")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(OSError, match="disk full"):
        install_set_files(out, files)
    monkeypatch.undo()
    assert _listing(out) == before  # the old window and labels, no temporary files
    install_set_files(out, files)
    want = [("labels.csv", b"new labels\n")]
    if new_window is not None:
        want.append(("window.json", new_window.encode()))
    assert _listing(out) == want
