"""A :class:`Report` as one self-contained HTML file or as Markdown + PNG files in a folder,
written atomically (built next to the target, then renamed into place)."""

from __future__ import annotations

import base64
import html
import math
import os
import shutil
import tempfile
from pathlib import Path

from vplnet._atomic import write_text_atomically
from vplnet.report._build import ordinal

__all__ = ["FORMATS", "check_target", "render", "write_report"]

FORMATS = ("html", "md")
MARKDOWN_NAME = "report.md"


def _pct(v, digits=1):
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) \
        else f"{100.0 * v:.{digits}f} %"


def _balanced(scores, prefix):
    vals = [v for k, v in scores.recall.items() if k.startswith(prefix) and not math.isnan(v)]
    return sum(vals) / len(vals) if vals else float("nan")


# -- the content, once, for both formats ---------------------------------------------------

class _Table:
    def __init__(self, head, rows, numeric_from=1):
        self.head, self.rows, self.numeric_from = list(head), [list(r) for r in rows], numeric_from


class _Figure:
    def __init__(self, fig):
        self.fig = fig


def _sections(report):
    """``[(heading, [str | _Table | _Figure, ...]), ...]``."""
    figs = {f.name: f for f in report.figures}
    out = [_set_and_protocol(report, figs), *_rate_tables(report), _confusions(report, figs),
           _codebook(report, figs)]
    if "errors.png" in figs:
        out.append(("Examples of errors", [_Figure(figs["errors.png"])]))
    out.append(_sweep(report, figs))
    if report.notes:
        out.append(("Notes", list(report.notes)))
    return out


def _counts(report):
    """Test windows and all windows of the set."""
    n_test = len(report.y_true)
    return n_test, report.n_samples if report.n_samples is not None else n_test


def _window_line(window):
    """``meta["window"]`` (``Window.to_dict()``) in words, for the report's head."""
    rect = window.get("rect")
    if rect is None:
        where = "the whole frame"
    elif all(isinstance(v, int) for v in rect):
        where = f"the rectangle x, y, w, h = {', '.join(str(v) for v in rect)} pixels"
    else:
        where = (f"the rectangle x, y, w, h = {', '.join(f'{v:g}' for v in rect)} of the "
                 "frame")
    size = window.get("size") or (81, 59)
    norm = window.get("normalize")
    return (f"Window: {size[0]} x {size[1]} pixels cut from {where}, {window.get('fit')}"
            + (f", normalised ({norm})" if norm else "") + ".")


def _set_and_protocol(report, figs=None):
    rows = report.rows
    n_test, n_all = _counts(report)
    if report.protocol == "view":
        folds = (f"view: trained on every {ordinal(report.every)} pose of each class "
                 f"({n_all - n_test} windows), tested on the other {n_test}; every table "
                 "and picture below is of the test windows")
    else:
        folds = ("leave-one-out" if report.protocol == "loo"
                 else f"{report.protocol}, {report.n_splits} folds") \
            + "; every window is predicted by a model that did not see it"
    features = rows[0].features if rows else "raw"
    configuration = report.meta.get("configuration")
    return ("Set and protocol", [
        f"Data: {report.dataset}" if report.dataset else "Data: (in memory)",
        f"{report.summary}.",
        *([f"Classifier: {configuration}; the baselines run on the same features "
           f"({features})."] if configuration else []),
        f"Protocol: {folds}. "
        f"Seed {report.meta.get('random_state')}; vplnet {report.meta.get('vplnet')}; "
        f"{report.meta.get('created')}; {report.meta.get('seconds', float('nan')):.1f} s.",
        *([_window_line(report.meta["window"])] if report.meta.get("window") else []),
        *([_Figure(figs["frames.png"])] if figs and "frames.png" in figs else []),
    ])


def _rate_tables(report):
    """The paper's table, where the errors fall, per-task and per-class recall."""
    rows, vpl = report.rows, report.vpl
    out = []
    table = _Table(("classifier", "features", "configuration", "gesture + object", "paper",
                    "stability", "paper", "gesture windows right", "object windows right",
                    "time"), [], numeric_from=3)
    for r in rows:
        s = r.scores
        table.rows.append([
            r.label, r.features, r.config or "-", _pct(s.scene),
            _pct(r.paper.scene, 0) if r.paper else "-", _pct(s.stability),
            _pct(r.paper.stability, 0) if r.paper else "-",
            f"{s.n_gestures - s.gesture_errors}/{s.n_gestures}",
            f"{s.n_objects - s.object_errors}/{s.n_objects}", f"{r.seconds:.1f} s"])
    out.append(("Recognition rates (the paper's table)", [
        "The paper's two figures (Heidemann & Ritter 2003, leave-one-out on 130 gesture and "
        "60 object camera images): gesture + object, the windows whose gesture or object is "
        "recognised; stability, on the object windows recognised as an object. VPL "
        "91 % / 84 %, plain PCA (N_VQ = 1) 86 % / 78 %, both on the raw grey windows (so "
        "shown beside a row of that configuration on raw windows only).", table]))

    table = _Table(("classifier", "errors", "gesture errors", "gestures taken for an object",
                    "object errors", "objects taken for a gesture", "across the domains",
                    "within a domain"), [])
    for r in rows:
        s = r.scores
        table.rows.append([r.label, s.scene_errors, s.gesture_errors, s.gesture_as_object,
                           s.object_errors, s.object_as_gesture, s.cross_domain_errors,
                           s.scene_errors - s.cross_domain_errors])
    out.append(("Where the errors fall", [
        "Scene errors split by the true domain (the paper: errors mostly on gestures), and "
        "by whether they cross the gesture / object divide.", table]))

    labels = [r.label for r in rows]
    table = _Table(["task", "windows (VPL)"] + labels, [], numeric_from=1)
    table.rows.append(["gesture windows: accuracy", vpl.n_gestures]
                      + [_pct(r.scores.gesture) for r in rows])
    table.rows.append(["gestures: mean per-class recall", vpl.n_gestures]
                      + [_pct(_balanced(r.scores, "gesture:")) for r in rows])
    table.rows.append(["object windows: accuracy", vpl.n_objects]
                      + [_pct(r.scores.object) for r in rows])
    table.rows.append(["objects: mean per-class recall", vpl.n_objects]
                      + [_pct(_balanced(r.scores, "object:")) for r in rows])
    table.rows.append(["stability (objects recognised): accuracy", vpl.n_stability]
                      + [_pct(r.scores.stability) for r in rows])
    table.rows.append(["stability: mean per-class recall", vpl.n_stability]
                      + [_pct(_balanced(r.scores, "stability:")) for r in rows])
    out.append(("Per-task recall", [table]))

    support = dict(zip(vpl.scene_labels, vpl.scene_confusion.sum(axis=1).tolist()))
    support.update({f"stability:{k}": n for k, n in
                    zip(vpl.stability_labels, vpl.stability_confusion.sum(axis=1).tolist())})
    classes = list(dict.fromkeys(k for r in rows for k in r.scores.recall))
    order = {"gesture": 0, "object": 1, "stability": 2}
    classes.sort(key=lambda k: (order.get(k.partition(":")[0], 3),))
    table = _Table(["class", "task", "windows (VPL)"] + labels, [], numeric_from=2)
    for k in classes:
        task, _, name = k.partition(":")
        table.rows.append([name, task, support.get(k, 0)]
                          + [_pct(r.scores.recall.get(k, float("nan"))) for r in rows])
    out.append(("Per-class recall", [
        "Recall of every class: gesture and object classes on the scene (a window taken "
        "for another class or for the other domain is a miss); stability classes on the "
        "object windows recognised as an object (the VPL's count given).", table]))
    return out


def _confusions(report, figs):
    vpl = report.vpl
    blocks = [_Figure(figs["confusion.png"])] if "confusion.png" in figs else []
    table = _Table(["true \\ predicted"] + list(vpl.scene_labels),
                   [[lab] + row for lab, row in zip(vpl.scene_labels,
                                                    vpl.scene_confusion.tolist())])
    blocks += ["The VPL's scene confusion matrix in numbers (rows: true, columns: "
               "predicted):", table]
    return ("Confusion matrices", blocks)


def _codebook(report, figs):
    n_test, n_all = _counts(report)
    features = report.rows[0].features if report.rows else "raw"
    blocks = [_Figure(figs[n]) for n in ("codebook.png", "codebook_use.png",
                                         "local_components.png") if n in figs]
    space = "" if features == "raw" else f" ({features.partition(':')[0].upper()} space)"
    table = _Table(("cell", "windows won", "win frequency", "majority class", "its share",
                    "PCs", f"variance in its PCs{space}"), [])
    for c in report.codebook:
        table.rows.append([c["cell"], c["won"], f"{c['frequency']:.3f}", c["majority"] or "-",
                           _pct(c["share"], 0), c["n_components"], _pct(c["explained"])])
    n_cells = len(report.codebook)
    if report.protocol == "view":
        blocks.append(f"The VPL trained on the {n_all - n_test} training windows (the model "
                      f"tested); windows won, win frequency and majority class are of the "
                      f"{n_test} test windows, the variance in the PCs of the training "
                      f"windows; uniform use would be 1/{n_cells} = "
                      f"{1 / max(n_cells, 1):.3f} per cell.")
    else:
        blocks.append(f"The VPL fitted on all {n_test} windows; uniform use would be "
                      f"1/{n_cells} = {1 / max(n_cells, 1):.3f} per cell.")
    if space:
        blocks.append(f"The cells and their PCs live in the space of the features {features}"
                      ": the variance in a cell's PCs is the share of the total variance of "
                      "its training windows' feature vectors, not of their pixels.")
    blocks.append(table)
    return ("The codebook and the local PCA nets", blocks)


def _sweep(report, figs):
    if report.sweep is None:
        return ("Parameter sweep (the paper's Fig. 8)", [
            "No sweep was given. `vplnet sweep DATASET --out results.csv` runs the paper's "
            "Fig. 8 grid (N_VQ = 1..14 x N_PCA = 4, 6, 8, 12); `vplnet report ... --sweep "
            "results.csv` then adds the curves here."])
    blocks = [_Figure(figs[n]) for n in ("sweep_scene.png", "sweep_stability.png")
              if n in figs]
    table = _Table(("classifier", "model", "N_VQ", "N_PCA", "N_LLM", "gesture + object",
                    "stability"), [], numeric_from=2)
    for r in report.sweep:
        table.rows.append([r.label, r.model, *("-" if v is None else v
                                               for v in (r.n_vq, r.n_pca, r.n_llm)),
                           _pct(r.scene), _pct(r.stability)])
    blocks.append(table)
    return ("Parameter sweep (the paper's Fig. 8)", blocks)


# -- HTML ----------------------------------------------------------------------------------

_CSS = """body{font-family:sans-serif;max-width:1400px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.2em;font-size:90%}
th,td{border:1px solid #bbb;padding:.2em .5em}th{background:#eee}
td.n{text-align:right}figure{margin:1em 0}img{max-width:100%;height:auto}
figcaption{font-size:90%;color:#444}"""


def _html_table(t):
    e = html.escape
    head = "".join(f"<th>{e(str(h))}</th>" for h in t.head)
    body = []
    for row in t.rows:
        cells = "".join(
            f'<td class="n">{e(str(v))}</td>' if j >= t.numeric_from else f"<td>{e(str(v))}</td>"
            for j, v in enumerate(row))
        body.append(f"<tr>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _html(report):
    e = html.escape
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>{e(report.title)}</title><style>{_CSS}</style></head><body>",
             f"<h1>{e(report.title)}</h1>"]
    for heading, blocks in _sections(report):
        parts.append(f"<h2>{e(heading)}</h2>")
        for b in blocks:
            if isinstance(b, _Table):
                parts.append(_html_table(b))
            elif isinstance(b, _Figure):
                data = base64.b64encode(b.fig.png).decode("ascii")
                parts.append(f'<figure><img alt="{e(b.fig.title)}" '
                             f'src="data:image/png;base64,{data}">'
                             f"<figcaption><b>{e(b.fig.title)}.</b> {e(b.fig.caption)}"
                             "</figcaption></figure>")
            else:
                parts.append(f"<p>{e(str(b))}</p>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


# -- Markdown ------------------------------------------------------------------------------

def _md_escape(text):
    text = str(text).replace("\\", "\\\\")
    for ch in "|*_`[]<>#":
        text = text.replace(ch, "\\" + ch)
    return text.replace("\n", " ")


def _md_table(t):
    lines = ["| " + " | ".join(_md_escape(h) for h in t.head) + " |",
             "| " + " | ".join("---:" if j >= t.numeric_from else "---"
                               for j in range(len(t.head))) + " |"]
    lines += ["| " + " | ".join(_md_escape(v) for v in row) + " |" for row in t.rows]
    return "\n".join(lines)


def _markdown(report):
    parts = [f"# {_md_escape(report.title)}"]
    for heading, blocks in _sections(report):
        parts.append(f"## {_md_escape(heading)}")
        for b in blocks:
            if isinstance(b, _Table):
                parts.append(_md_table(b))
            elif isinstance(b, _Figure):
                parts.append(f"![{_md_escape(b.fig.title)}]({b.fig.name})\n\n"
                             f"*{_md_escape(b.fig.title)}.* {_md_escape(b.fig.caption)}")
            else:
                parts.append(_md_escape(b))
    return "\n\n".join(parts) + "\n"


def render(report, format="html"):
    """The report as text: an HTML document, or Markdown that references ``<name>.png``."""
    if format not in FORMATS:
        raise ValueError(f"format={format!r} is unknown; expected one of {list(FORMATS)}.")
    return _html(report) if format == "html" else _markdown(report)


# -- writing -------------------------------------------------------------------------------

def check_target(path, format="html", *, overwrite=False):
    """Refuse a target that cannot or must not be written, before any work is done.

    An HTML report is one file: an existing folder there, or an existing non-empty file
    without `overwrite`, is refused.  A Markdown report is a folder (``report.md`` and the
    PNG files): an existing file there, or a non-empty folder without `overwrite`, is
    refused.  The parent folder must exist.

    Raises
    ------
    ValueError
        Naming the path and what is wrong.
    """
    if format not in FORMATS:
        raise ValueError(f"format={format!r} is unknown; expected one of {list(FORMATS)}.")
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{path}: the folder {parent} does not exist")
    if format == "html":
        if path.is_dir():
            raise ValueError(f"{path} is a folder; an HTML report is one file (give a file "
                             "name, or --format md for a folder)")
        if path.exists() and path.stat().st_size > 0 and not overwrite:
            raise ValueError(f"{path} exists and is not empty; refusing to replace it "
                             "(pass --overwrite, or overwrite=True in Python)")
    else:
        if path.exists() and not path.is_dir():
            raise ValueError(f"{path} is a file; a Markdown report is a folder of "
                             f"{MARKDOWN_NAME} and PNG files (give a folder name)")
        if path.is_dir() and any(path.iterdir()) and not overwrite:
            raise ValueError(f"{path} exists and is not empty; refusing to replace it "
                             "(pass --overwrite, or overwrite=True in Python)")


def _fsync(path):
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def write_report(report, path, *, format="html", overwrite=False):
    """Write `report` atomically; never leave a half-written report.

    Parameters
    ----------
    report : Report
        From :func:`build_report`.
    path : str or path-like
        ``format="html"``: the file (PNG pictures embedded as base64 data URIs, no
        external assets).  ``format="md"``: a folder that gets ``report.md`` and one PNG
        file per picture.
    format : {"html", "md"}, default="html"
    overwrite : bool, default=False
        Replace an existing non-empty target (see :func:`check_target`).

    Returns
    -------
    path : pathlib.Path
        The HTML file, or the Markdown file inside the folder.

    Raises
    ------
    ValueError
        A target that :func:`check_target` refuses.
    """
    check_target(path, format, overwrite=overwrite)
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    text = render(report, format)
    if format == "html":
        write_text_atomically(path, text)
        return path
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent))
    old = None
    try:
        for f in report.figures:
            (tmp / f.name).write_bytes(f.png)
        (tmp / MARKDOWN_NAME).write_text(text, encoding="utf-8")
        for f in tmp.iterdir():
            _fsync(f)
        if path.exists():  # an empty folder, or overwrite: move it aside, then swap
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=parent))
            os.replace(path, old / "previous")
        os.replace(tmp, path)
    except BaseException:
        if old is not None and not path.exists():
            os.replace(old / "previous", path)  # put the previous report back
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return path / MARKDOWN_NAME
