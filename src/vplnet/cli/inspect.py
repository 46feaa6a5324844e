"""``vplnet inspect``: what a model file holds."""

from __future__ import annotations

import sys

from vplnet.cli._common import PROG


def add(subparsers) -> None:
    p = subparsers.add_parser(
        "inspect",
        help="print what a model file holds (metadata only; the file is not changed)",
        description=(
            "Print the metadata of a model file written by vplnet.io.save_model: format and "
            "vplnet version, the estimator and its parameters, the input size and "
            "processing window, the channels, the cells and the training data's checksum. "
            "Only the metadata is read; no arrays are loaded and no code is executed."),
    )
    p.add_argument("model", metavar="MODEL", help="the model file (.npz)")
    p.set_defaults(func=run)


def run(args) -> int:
    from vplnet.io import ModelFileError, model_info

    try:
        info = model_info(args.model)
    except ModelFileError as exc:
        print(f"{PROG} inspect: error: {exc}", file=sys.stderr)
        return 1
    params = ", ".join(f"{k}={v!r}" for k, v in sorted(info.get("params", {}).items()))
    print(f"{info['path']}: vplnet model, format {info['format']} version "
          f"{info['format_version']}, written by vplnet {info.get('vplnet_version', '?')} "
          f"on {info.get('created', '?')} ({info['file_size']:,} bytes)")
    print(f"estimator: {info['estimator']}({params})")
    window = info.get("window")
    if window is None:
        wtext = "no window stored"
    else:
        w, h = window["size"]
        wtext = (f"window {w} x {h} pixels, rect {window['rect']}, fit {window['fit']}, "
                 f"normalize {window['normalize']}")
    print(f"input: {info.get('n_features_in')} features; {wtext}")
    desc = info.get("descriptor")
    if isinstance(desc, dict):
        dparams = ", ".join(f"{k}={v!r}" for k, v in sorted((desc.get("params") or {}).items()))
        print(f"descriptor: {desc.get('name')}({dparams}) -> "
              f"{info.get('n_descriptor_features')} features")
    else:
        print("descriptor: none (the nets see the raw windows, as in the paper)")
    channels = info.get("channels") or {}
    names = channels.get("names") or []
    groups = channels.get("groups")
    if groups:
        parts = [f"{g} ({len(v)}): {', '.join(v) if v else '-'}" for g, v in groups.items()]
        print(f"channels: {len(names)}; " + "; ".join(parts))
    else:
        print(f"classes ({len(names)}): {', '.join(names)}")
    print(f"cells: {info.get('n_cells')} (of n_vq={info.get('params', {}).get('n_vq')}), "
          f"{info.get('n_training_windows')} training windows")
    print(f"data checksum: {info.get('data_checksum') or 'not stored'}")
    return 0
