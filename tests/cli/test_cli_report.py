"""``vplnet report`` and vplnet.report: the HTML report parses, its tables carry
task_report's figures of an independent cross-validation, its pictures decode as PNG; the
Markdown report writes the PNGs it references; labels are escaped; an existing report is
never replaced without --overwrite; bad usage is exit 2 with one line.  With a descriptor
(the default preset's HOG), the report names the features, runs the baselines on them,
measures the variance in the PCs in their space and says so in the captions."""

import base64
import csv
import html
import io
import math
import re
from html.parser import HTMLParser

import numpy as np
import pytest
from PIL import Image

from vplnet import HandCameraClassifier
from vplnet.cli import main
from vplnet.data import Window, load_image_set, make_hand_camera_set
from vplnet.evaluation import ResultRow, SweepResult, baselines, cross_validate_predict, task_report

ODD = 'co<m>e & "x|y"'  # a gesture label that HTML and Markdown must escape
SMALL = ["--n-vq", "3", "--n-pca", "2", "--n-llm", "2"]  # where the figures are not compared


def pct(v):
    return "n/a" if math.isnan(v) else f"{100 * v:.1f} %"


@pytest.fixture(scope="module")
def image_set(tmp_path_factory):
    """66 PNG files (36 gestures, 30 grasps) + labels.csv; "come" relabelled to ODD."""
    root = tmp_path_factory.mktemp("set")
    data = make_hand_camera_set(36, 30, random_state=0)
    (root / "img").mkdir()
    with open(root / "labels.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "gesture", "object", "stability"])
        for i, (image, row) in enumerate(zip(data.images, data.targets)):
            name = f"img/{i:03d}.png"
            Image.fromarray(np.round(image * 255).astype(np.uint8), mode="L").save(root / name)
            w.writerow([name, ODD if row[0] == "come" else row[0], row[1], row[2]])
    return root


@pytest.fixture(scope="module")
def reference(image_set):
    """task_report of the VPL and of plain PCA, cross-validated as the report does."""
    s = load_image_set(image_set)
    X, Y = s.windows(Window()), s.targets
    cv = {"protocol": "stratified", "n_splits": 3, "random_state": 0}
    vpl = task_report(Y, cross_validate_predict(
        HandCameraClassifier(12, 8, 20, random_state=0), X, Y, **cv))
    pca = task_report(Y, cross_validate_predict(
        baselines(0)["plain PCA (VPL N_VQ=1)"], X, Y, **cv))
    return {"VPL": vpl, "plain PCA (VPL N_VQ=1)": pca}


class _Page(HTMLParser):
    """Tables (under the h2 before them) as lists of rows of cell texts, and the images."""

    def __init__(self):
        super().__init__()
        self.tables, self.images, self.tags, self._h2 = [], [], [], ""
        self._cell = self._in_h2 = None

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        if tag == "h2":
            self._in_h2, self._h2 = True, ""
        elif tag == "table":
            self.tables.append((self._h2, []))
        elif tag == "tr":
            self.tables[-1][1].append([])
        elif tag in ("td", "th"):
            self._cell = ""
        elif tag == "img":
            self.images.append(a["src"])

    def handle_endtag(self, tag):
        if tag == "h2":
            self._in_h2 = False
        elif tag in ("td", "th"):
            self.tables[-1][1][-1].append(self._cell)
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell += data
        if self._in_h2:
            self._h2 += data


def _tables(page, heading):
    return [rows for h, rows in page.tables if h == heading]


def _row(rows, first):
    (row,) = [r for r in rows if r[0] == first]
    return row


def _png(data):
    with Image.open(io.BytesIO(data)) as im:
        assert im.format == "PNG"
        im.load()
        return im.size


def _no_traceback(captured):
    assert "Traceback" not in captured.out + captured.err


def test_html_report_carries_the_task_report_figures(image_set, reference, tmp_path, capsys):
    out = tmp_path / "report.html"
    code = main(["report", str(image_set), "--out", str(out), "--protocol", "stratified",
                 "--n-splits", "3", "--n-jobs", "1", "--preset", "paper"])
    captured = capsys.readouterr()
    _no_traceback(captured)
    assert code == 0, captured.err
    vpl = reference["VPL"]
    assert f"wrote {out} (html, 5 pictures, 7 classifiers" in captured.out
    assert f"VPL: gesture+object {pct(vpl.scene)}, stability {pct(vpl.stability)} " \
           "(paper: 91 % / 84 %)" in captured.out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]  # no temp files

    text = out.read_text(encoding="utf-8")
    page = _Page()
    page.feed(text)
    page.close()
    assert not {"script", "link", "iframe"} & set(page.tags)
    assert "http://" not in text and "https://" not in text

    assert ("Classifier: HandCameraClassifier: features raw (the window's 4779 grey values), "
            "N_VQ=12, N_PCA=8, N_LLM=20, wta LLM, cells by nearest; the baselines run on the "
            "same features (raw).") in html.unescape(text)

    (table,) = _tables(page, "Recognition rates (the paper's table)")
    assert table[0][:3] == ["classifier", "features", "configuration"]
    for label, r in reference.items():
        row = _row(table, label)
        assert row[3] == pct(r.scene) and row[5] == pct(r.stability)
        assert row[7] == f"{r.n_gestures - r.gesture_errors}/{r.n_gestures}"
        assert row[8] == f"{r.n_objects - r.object_errors}/{r.n_objects}"
    assert _row(table, "VPL")[1:3] == ["raw", "N_VQ=12 N_PCA=8 N_LLM=20"]
    assert _row(table, "VPL")[4:7:2] == ["91 %", "84 %"]
    assert _row(table, "plain PCA (VPL N_VQ=1)")[4:7:2] == ["86 %", "78 %"]
    assert [r[0] for r in table[1:]] == ["VPL", "plain PCA (VPL N_VQ=1)",
                                         "PCA-20 + 1-NN (eigenspace)", "raw-pixel 1-NN",
                                         "PCA-50 + RBF-SVM", "raw-pixel linear SVM",
                                         "raw-pixel RBF-SVM"]
    assert {r[1] for r in table[1:]} == {"raw"}

    (errors,) = _tables(page, "Where the errors fall")
    assert _row(errors, "VPL")[1:] == [str(v) for v in (
        vpl.scene_errors, vpl.gesture_errors, vpl.gesture_as_object, vpl.object_errors,
        vpl.object_as_gesture, vpl.cross_domain_errors,
        vpl.scene_errors - vpl.cross_domain_errors)]

    (tasks,) = _tables(page, "Per-task recall")
    assert tasks[0][2] == "VPL"
    assert _row(tasks, "gesture windows: accuracy")[1:3] == [str(vpl.n_gestures),
                                                           pct(vpl.gesture)]
    assert _row(tasks, "object windows: accuracy")[2] == pct(vpl.object)
    assert _row(tasks, "stability (objects recognised): accuracy")[1:3] == [
        str(vpl.n_stability), pct(vpl.stability)]
    stab = [v for k, v in vpl.recall.items() if k.startswith("stability:")]
    assert _row(tasks, "stability: mean per-class recall")[2] == pct(sum(stab) / len(stab))

    (classes,) = _tables(page, "Per-class recall")
    shown = {(r[1], r[0]): r for r in classes[1:]}
    assert len(shown) == len(vpl.recall) == 6 + 5 + 3
    for key, value in vpl.recall.items():
        task, _, name = key.partition(":")
        assert shown[(task, name)][3] == pct(value), key
    assert ("gesture", ODD) in shown  # the label, unescaped by the parser: exact
    assert "co&lt;m&gt;e &amp; &quot;x|y&quot;" in text and ODD not in text

    (confusion,) = _tables(page, "Confusion matrices")
    assert [[int(v) for v in r[1:]] for r in confusion[1:]] == vpl.scene_confusion.tolist()
    assert confusion[0][1:] == list(vpl.scene_labels)

    assert len(page.images) == 5
    for src in page.images:
        prefix = "data:image/png;base64,"
        assert src.startswith(prefix)
        w, h = _png(base64.b64decode(src[len(prefix):], validate=True))
        assert w > 300 and h > 200


def test_markdown_report_writes_the_pngs_it_references(image_set, reference, tmp_path,
                                                      capsys):
    out = tmp_path / "md"
    code = main(["report", str(image_set), "--out", str(out), "--format", "md",
                 "--protocol", "stratified", "--n-splits", "3", "--no-baselines",
                 "--n-jobs", "1", "--preset", "paper"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert f"wrote {out / 'report.md'} (md, 5 pictures, 2 classifiers" in captured.out
    text = (out / "report.md").read_text(encoding="utf-8")
    refs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert sorted(refs) == sorted(p.name for p in out.glob("*.png")) == [
        "codebook.png", "codebook_use.png", "confusion.png", "errors.png",
        "local_components.png"]
    for name in refs:
        _png((out / name).read_bytes())
    vpl = reference["VPL"]
    assert f"| VPL | raw | N\\_VQ=12 N\\_PCA=8 N\\_LLM=20 | {pct(vpl.scene)} | 91 % | " \
           f"{pct(vpl.stability)} | 84 % |" in text
    assert "| co\\<m\\>e & \"x\\|y\" | gesture |" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["md"]


def test_an_existing_report_is_refused_unless_overwrite(tmp_path, capsys):
    html_out = tmp_path / "r.html"
    html_out.write_text("keep")
    md_out = tmp_path / "md"
    md_out.mkdir()
    (md_out / "notes.txt").write_text("keep")
    for argv in (["--out", str(html_out)], ["--out", str(md_out), "--format", "md"]):
        assert main(["report", "--quick", *argv]) == 2
        captured = capsys.readouterr()
        assert "exists and is not empty; refusing to replace it (pass --overwrite" \
               in captured.err
        assert "cross-validating" not in captured.err  # refused before any work
        _no_traceback(captured)
    assert html_out.read_text() == "keep" and (md_out / "notes.txt").read_text() == "keep"
    # an HTML report over a folder, a Markdown one over a file
    assert main(["report", "--quick", "--out", str(md_out), "--overwrite"]) == 2
    assert "is a folder; an HTML report is one file" in capsys.readouterr().err
    assert main(["report", "--quick", "--out", str(html_out), "--format", "md"]) == 2
    assert "is a file; a Markdown report is a folder" in capsys.readouterr().err

    assert main(["report", "--quick", "--out", str(md_out), "--format", "md", "--overwrite",
                 "--protocol", "stratified", "--n-splits", "3", "--no-baselines",
                 "--n-jobs", "1", *SMALL]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in md_out.iterdir()) == [
        "codebook.png", "codebook_use.png", "confusion.png", "errors.png",
        "local_components.png", "report.md"]  # the old folder replaced, not merged
    assert sorted(p.name for p in tmp_path.iterdir()) == ["md", "r.html"]


@pytest.mark.parametrize("argv, message", [
    (["--quick", "--protocol", "stratified", "--n-splits", "1"],
     "--n-splits 1: stratified needs at least 2"),
    (["--quick", "--protocol", "group"], "the synthetic set has no groups"),
    (["--quick", "--sweep", "no-such-results.csv"],
     "--sweep no-such-results.csv does not exist or is not a file"),
    (["--quick", "--columns", "gesture=class_name"], "apply to a DATASET"),
    (["--quick", "--protocol", "view"], "--protocol view: the synthetic set has no poses"),
    (["--quick", "--protocol", "view", "--every", "1"],
     "--every 1: the view protocol needs at least 2"),
    (["--protocol", "leave-two-out"], "invalid choice: 'leave-two-out'"),
    (["--format", "pdf"], "invalid choice: 'pdf'"),
    (["--quick"], "the following arguments are required: --out"),
])
def test_bad_usage_is_exit_2_with_one_line(argv, message, tmp_path, capsys):
    if argv != ["--quick"]:
        argv = [*argv, "--out", str(tmp_path / "r.html")]
    assert main(["report", *argv]) == 2
    captured = capsys.readouterr()
    assert message in captured.err
    _no_traceback(captured)
    assert list(tmp_path.iterdir()) == []


def test_dataset_usage_errors(image_set, tmp_path, capsys):
    out = str(tmp_path / "r.html")
    for argv, message in (
            ([str(image_set), "--synthetic"], "give DATASET"),
            ([str(image_set), "--quick"], "--quick applies to the built-in synthetic set"),
            ([str(tmp_path / "missing")], "does not exist or is not a folder"),
            ([str(image_set), "--protocol", "group"], "has no group column")):
        assert main(["report", *argv, "--out", out]) == 2
        captured = capsys.readouterr()
        assert message in captured.err, argv
        _no_traceback(captured)
    assert not (tmp_path / "r.html").exists()


def test_sweep_files_become_fig8_and_a_table(tmp_path, capsys):
    plain = tmp_path / "plain.csv"
    with open(plain, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["model", "n_vq", "n_pca", "n_llm", "scene", "stability"])
        w.writerows([["VPL", 1, 8, 20, 0.75, 0.5], ["VPL", 2, 8, 20, 0.8125, 0.625],
                     ["VPL", 3, 8, 20, 0.875, 0.5], ["raw-pixel 1-NN", "", "", "", 0.8, ""]])
    out = tmp_path / "r.html"
    code = main(["report", "--quick", "--out", str(out), "--sweep", str(plain),
                 "--protocol", "stratified", "--n-splits", "3", "--no-baselines",
                 "--n-jobs", "1", *SMALL])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    page = _Page()
    page.feed(out.read_text(encoding="utf-8"))
    assert len(page.images) == 7  # + Fig. 8 (scene) and the stability curves
    (table,) = _tables(page, "Parameter sweep (the paper's Fig. 8)")
    assert [r[2:] for r in table[1:]] == [
        ["1", "8", "20", "75.0 %", "50.0 %"], ["2", "8", "20", "81.2 %", "62.5 %"],
        ["3", "8", "20", "87.5 %", "50.0 %"], ["-", "-", "-", "80.0 %", "n/a"]]

    # a results file of vplnet sweep (the sweep's own type reads it)
    def row(label, model, n_vq, scene):
        return ResultRow(label=label, model=model, n_vq=n_vq, n_pca=None if n_vq is None else 4,
                        n_llm=None if n_vq is None else 20, params={}, protocol="stratified",
                        n_splits=3, random_state=0, scene=scene, stability=float("nan"),
                        gesture=scene, object=1.0, n_windows=66, n_gestures=36, n_objects=30,
                        n_stability=0)
    sweep_file = tmp_path / "sweep.json"
    SweepResult(rows=[row("plain PCA (VPL N_VQ=1)", "VPL", 1, 0.5), row("VPL", "VPL", 2, 0.625),
                      row("raw-pixel 1-NN", "baseline", None, 0.75)],
                meta={"protocol": "stratified", "n_splits": 3}).to_json(sweep_file)
    out2 = tmp_path / "r2.html"
    assert main(["report", "--quick", "--out", str(out2), "--sweep", str(sweep_file),
                 "--protocol", "stratified", "--n-splits", "3", "--no-baselines",
                 "--n-jobs", "1", *SMALL]) == 0
    captured = capsys.readouterr()
    assert "note: sweep" in captured.out and "no stability curves" in captured.out
    page = _Page()
    page.feed(out2.read_text(encoding="utf-8"))
    assert len(page.images) == 6  # Fig. 8 only: the rows have no stability rates
    (table,) = _tables(page, "Parameter sweep (the paper's Fig. 8)")
    assert [r[0] for r in table[1:]] == ["plain PCA (VPL N_VQ=1)", "VPL", "raw-pixel 1-NN"]
    assert [r[5] for r in table[1:]] == ["50.0 %", "62.5 %", "75.0 %"]


def test_a_bad_sweep_file_fails_before_the_work(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("model,n_vq,scene\nVPL,1,0.5\n")
    assert main(["report", "--quick", "--out", str(tmp_path / "r.html"), "--sweep",
                 str(bad)]) == 1
    captured = capsys.readouterr()
    assert f"{bad} is not a sweep results file" in captured.err
    assert "n_pca, n_llm, stability" in captured.err
    assert "cross-validating" not in captured.err
    bad.write_text("model,n_vq,n_pca,n_llm,scene,stability\nVPL,1,8,20,1.5,0.5\n")
    assert main(["report", "--quick", "--out", str(tmp_path / "r.html"), "--sweep",
                 str(bad)]) == 1
    assert "line 2, column scene: 1.5 is not a rate in [0, 1]" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_without_matplotlib_the_report_names_the_extra(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["report", "--quick", "--out", str(tmp_path / "r.html")]) == 1
    assert 'pip install "vplnet[plot]"' in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_view_protocol_reports_on_the_test_windows(coil_six, tmp_path, capsys):
    from vplnet.evaluation._metrics import scene_labels

    out = tmp_path / "view.html"
    small = ["--preset", "paper", "--n-vq", "4", "--n-pca", "4", "--n-llm", "4"]
    code = main(["report", str(coil_six), "--columns", "object=object,pose=angle_deg",
                 "--protocol", "view", "--every", "4", "--out", str(out), "--n-jobs", "1",
                 *small])
    captured = capsys.readouterr()
    _no_traceback(captured)
    assert code == 0, captured.err

    # the reference: the view split of vplnet evaluate, scored on the test rows only
    s = load_image_set(coil_six, columns={"object": "object", "pose": "angle_deg"})
    X, Y, poses = s.windows(Window()), s.targets, s.pose_indices()
    assert len(Y) == 432 and sorted(set(poses)) == list(range(72))
    est = HandCameraClassifier(4, 4, 4, random_state=0)
    y_pred, test = cross_validate_predict(est, X, Y, protocol="view", poses=poses, every=4)
    assert test.tolist() == np.flatnonzero(poses % 4 != 0).tolist() and len(test) == 324
    vpl = task_report(Y[test], y_pred)
    nn_pred, _ = cross_validate_predict(baselines(0)["raw-pixel 1-NN"], X, Y,
                                        protocol="view", poses=poses, every=4)
    nn = task_report(Y[test], nn_pred)
    # measured: VPL 319 / 324 (object 6 taken for object 3 at 5 angles), 1-NN 324 / 324
    assert 0 < vpl.scene_errors < 20 and vpl.n_objects == 324

    assert "tested on 324 windows, trained on the 108 of every 4th pose" in captured.out
    assert f"VPL: gesture+object {pct(vpl.scene)}, stability n/a" in captured.out
    assert f"errors (VPL): {vpl.scene_errors} of 324 test windows" in captured.out
    page = _Page()
    page.feed(out.read_text(encoding="utf-8"))
    page.close()
    (table,) = _tables(page, "Recognition rates (the paper's table)")
    for label, r in (("VPL", vpl), ("raw-pixel 1-NN", nn)):
        row = _row(table, label)
        assert row[3] == pct(r.scene) and row[5] == "n/a"
        assert row[7:9] == ["0/0", f"{r.n_objects - r.object_errors}/324"]
    (errors,) = _tables(page, "Where the errors fall")
    assert _row(errors, "VPL")[1] == str(vpl.scene_errors)
    (classes,) = _tables(page, "Per-class recall")
    for key, value in vpl.recall.items():
        row = _row(classes, key.partition(":")[2])
        assert row[2:4] == ["54", pct(value)], key  # 54 test angles of each object
    (confusion,) = _tables(page, "Confusion matrices")
    assert [[int(v) for v in r[1:]] for r in confusion[1:]] == vpl.scene_confusion.tolist()
    assert sum(map(sum, vpl.scene_confusion.tolist())) == 324

    # the codebook of the model tested (trained on the 108 training views), counted on
    # the test windows
    train = np.flatnonzero(poses % 4 == 0)
    model = est.fit(X[train], Y[train])
    won = np.bincount(model.features(X[test])[0], minlength=model.n_cells_)
    (cells,) = _tables(page, "The codebook and the local PCA nets")
    assert [int(r[1]) for r in cells[1:]] == won.tolist() and won.sum() == 324
    scene = scene_labels(Y[test])
    cell_of = model.features(X[test])[0]
    for r in cells[1:]:
        c = int(r[0])
        labels, counts = np.unique(scene[cell_of == c], return_counts=True)
        if len(labels):
            assert r[3] == labels[np.argmax(counts)], r
    assert len(page.images) == 5
    text = out.read_text(encoding="utf-8")
    assert "tested on the other 324; every table and picture below is of the test" in text
    assert f"{vpl.scene_errors} misrecognised test windows" in text

    # the library: the same numbers, the test rows, and the errors captioned by set row
    from vplnet.report import build_report

    rep = build_report(X, Y, estimator=HandCameraClassifier(4, 4, 4, random_state=0),
                       protocol="view", poses=poses, every=4, baselines=False)
    assert rep.protocol == "view" and rep.every == 4 and rep.n_splits is None
    np.testing.assert_array_equal(rep.test_index, test)
    np.testing.assert_array_equal(rep.y_true, Y[test])
    np.testing.assert_array_equal(rep.y_pred, y_pred)
    assert rep.n_samples == 432 and len(rep.margins) == 324
    with pytest.raises(ValueError, match="protocol='view' needs poses"):
        build_report(X, Y, protocol="view", baselines=False)


def test_report_help_mentions_the_view_protocol(capsys):
    assert main(["report", "--help"]) == 0
    text = "".join(capsys.readouterr().out.split())  # wrapping aside
    assert "--protocol{loo,stratified,group,view}" in text
    assert "view:trainoneveryK-thposeofeachclass(--every),testontheothers,andreporton" \
           "thetestwindowsonly" in text
    assert "--everyKtheviewprotocoltrainsoneveryK-thpose(default:4)" in text
    assert "With--protocolview,allofitisofthetestwindows" in text


@pytest.fixture(scope="module")
def hands_and_parts(lsa16_dir, coil100_a_dir, tmp_path_factory):
    """A small real set like the paper's: 6 LSA16 handshapes of 2 signers (10 images
    each) as the gestures, 4 COIL-100 objects at every 40 degrees (9 each) as the parts:
    96 windows, a labels.csv next to links to the shared images (nothing copied)."""
    root = tmp_path_factory.mktemp("hands_and_parts")
    (root / "hands").symlink_to(lsa16_dir / "images", target_is_directory=True)
    (root / "parts").symlink_to(coil100_a_dir / "images", target_is_directory=True)
    rows = [["file", "gesture", "object"]]
    with open(lsa16_dir / "labels.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            if r["class_name"] in {"five", "fist", "index", "L", "thumb", "V"} \
                    and r["subject"] in {"1", "2"}:
                rows.append([r["file"].replace("images/", "hands/", 1), r["class_name"], ""])
    with open(coil100_a_dir / "labels.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            if r["object"] in {"2", "7", "12", "17"} and int(r["angle_deg"]) % 40 == 0:
                rows.append([r["file"].replace("images/", "parts/", 1), "", r["object"]])
    with open(root / "labels.csv", "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    assert len(rows) == 1 + 60 + 36
    return root


def _captions(text):
    """``{figure title: caption}`` of an HTML report."""
    return {html.unescape(t): html.unescape(c) for t, c in re.findall(
        r"<figcaption><b>(.*?)\.</b> (.*?)</figcaption>", text)}


@pytest.mark.parametrize("preset", ["recommended", "paper"])
def test_report_pictures_and_measures_the_features_of_its_preset(hands_and_parts, preset,
                                                                 tmp_path, capsys):
    """The default (recommended: HOG) and the paper's preset on real hands and parts: the
    configuration and features named, the baselines on the same features, the paper's
    figures only beside the paper's configuration on raw windows, the variance in each
    cell's PCs measured in the space the PCA nets see, the captions saying which."""
    from vplnet import make_classifier
    from vplnet.features import describe_descriptor

    out = tmp_path / "r.html"
    argv = ["report", str(hands_and_parts), "--out", str(out), "--protocol", "stratified",
            "--n-splits", "3", "--n-jobs", "1"]
    if preset == "paper":
        argv += ["--preset", "paper"]
    code = main(argv)
    captured = capsys.readouterr()
    _no_traceback(captured)
    assert code == 0, captured.err
    assert f"wrote {out} (html, 5 pictures, 7 classifiers" in captured.out

    s = load_image_set(hands_and_parts)
    X, Y = s.windows(Window()), s.targets
    est = make_classifier(preset, random_state=0)
    vpl = task_report(Y, cross_validate_predict(est, X, Y, protocol="stratified", n_splits=3,
                                                random_state=0))
    model = clone_fit(est, X, Y)
    F = model.describe(X).astype(np.float64)
    hog = preset == "recommended"
    assert F.shape == (96, 1944 if hog else 4779)
    cells = model.features(X)[0]

    text = out.read_text(encoding="utf-8")
    page = _Page()
    page.feed(text)
    page.close()
    p = est.get_params()
    features = describe_descriptor(p["descriptor"])
    assert features.partition(":")[0] == ("hog" if hog else "raw")
    config = (f"features {features} (HOG: 1944 numbers per window)" if hog else
              "features raw (the window's 4779 grey values)") + (
        f", N_VQ={p['n_vq']}, N_PCA={p['n_pca']}, N_LLM={p['n_llm']}, {p['llm_mode']} LLM, "
        f"cells by {p['cell_assignment']}")
    if not hog:
        assert config.endswith("N_VQ=12, N_PCA=8, N_LLM=20, wta LLM, cells by nearest")
    assert (f"Classifier: HandCameraClassifier: {config}; the baselines run on the same "
            f"features ({features}).") in html.unescape(text)
    (table,) = _tables(page, "Recognition rates (the paper's table)")
    assert {r[1] for r in table[1:]} == {features}  # every row on the same features
    names = [r[0] for r in table[1:]]
    prefix = "HOG" if hog else "raw-pixel"
    assert names == ["VPL", "plain PCA (VPL N_VQ=1)", "PCA-20 + 1-NN (eigenspace)",
                     f"{prefix} 1-NN", "PCA-50 + RBF-SVM", f"{prefix} linear SVM",
                     f"{prefix} RBF-SVM"]
    row = _row(table, "VPL")
    assert row[3] == pct(vpl.scene)
    assert row[2] == f"N_VQ={p['n_vq']} N_PCA={p['n_pca']} N_LLM={p['n_llm']}"
    # the paper's figures are of its configuration on raw windows
    assert row[4] == ("-" if hog else "91 %")

    # the codebook table: the variance in each cell's PCs, of its feature vectors
    (book,) = _tables(page, "The codebook and the local PCA nets")
    column = "variance in its PCs" + (" (HOG space)" if hog else "")
    assert book[0][-1] == column
    assert [int(r[1]) for r in book[1:]] == np.bincount(cells, minlength=model.n_cells_).tolist()
    for r in book[1:]:
        c = int(r[0])
        pca = model.pca_nets_[c]
        total = F[cells == c].var(axis=0, ddof=1).sum()
        assert r[5] == str(pca.n_components_)
        assert r[6] == pct(pca.explained_variance_.sum() / total), r

    captions = _captions(text)
    n_pcs = max(p.n_components_ for p in model.pca_nets_ if p is not None)
    if hog:
        book_caption = captions["Reference vectors of the VQ (VPL fitted on the whole set; "
                                "HOG space)"]
        assert book_caption.startswith("The reference vectors live in the HOG space (1944 "
                                       "numbers per window), not in pixels")
        assert "under each, the mean of the windows it wins, in pixels" in book_caption
        assert "The pictures: HOG orientation glyphs: in every 8 x 8 cell" in book_caption
        assert "averaged over the (up to 4) 2 x 2 blocks that hold the cell" in book_caption
        pcs = captions["Local principal components of every cell (HOG space)"]
        assert "the share of the variance of the cell's training feature vectors (HOG)" in pcs
        if n_pcs > 8:
            assert f"The first 8 of up to {n_pcs} components per cell are drawn" in pcs
        else:
            assert "The first" not in pcs
        assert f"live in the space of the features {features}" in text
    else:
        assert captions["Reference vectors of the VQ (VPL fitted on the whole set)"] \
            .startswith("One 81 x 59 grey image per cell (one grey scale for all)")
        pcs = captions["Local principal components of every cell"]
        assert "of the cell's training windows it explains." in pcs
        assert "The first" not in pcs and n_pcs == 8
    # the local PCs' picture: the window mean, the mean and 8 PCs per row (HOG), the
    # mean and 8 PCs (raw)
    sizes = {}
    for (alt, src) in re.findall(r'<img alt="([^"]*)" src="data:image/png;base64,([^"]+)"',
                                 text):
        sizes[alt] = _png(base64.b64decode(src, validate=True))
    assert len(sizes) == 5
    (lw, lh), = [v for k, v in sizes.items() if k.startswith("Local principal")]
    panels = 2 + min(n_pcs, 8) if hog else 9
    width = panels * (2.0 if hog else 1.6) + (panels + 1) * 0.08  # inches, at 72 dpi
    assert lw == pytest.approx(72 * width, abs=2)


def clone_fit(est, X, Y):
    from sklearn.base import clone

    return clone(est).fit(X, Y)
