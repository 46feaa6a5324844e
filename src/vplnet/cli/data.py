"""``vplnet data``: labelled image sets (``mix``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vplnet.cli._common import (
    RunError,
    UsageError,
    class_names,
    columns,
    image_set_inputs,
    positive,
    refuse_input_overlap,
    seed,
    set_summary,
)
from vplnet.data import (
    group_by_views,
    load_image_set,
    mix_image_sets,
    write_image_set,
)


def add(subparsers) -> None:
    p = subparsers.add_parser("data", help="labelled image sets: mix several into one")
    sub = p.add_subparsers(title="data commands", dest="data_command", metavar="DATA_COMMAND",
                           required=True)
    m = sub.add_parser(
        "mix",
        help="combine a gesture set and an object set into one (the paper-like domain)",
        description=(
            "Combine chosen classes of a gesture image set (e.g. LSA16 handshapes) and of an "
            "object image set (e.g. COIL-100 objects) into one labelled set, subsampled per "
            "class with a seed, written as OUT/labels.csv referring to the original images "
            "(or with --copy, the images copied into OUT/images). The inputs are not "
            "changed: an OUT that is, contains or lies inside an input is refused, and the old "
            "OUT/images and labels.csv are replaced only once the new ones are complete."),
    )
    for kind in ("gesture", "object"):
        m.add_argument(f"--{kind}s", metavar="DIR", default=None,
                       help=f"the {kind} set's folder (labels.csv)")
        m.add_argument(f"--{kind}-columns", type=columns, default=None, metavar="OURS=CSV,...",
                       help=f"name the {kind} set's CSV columns, e.g. "
                            + ("gesture=class_name,group=subject" if kind == "gesture"
                               else "object=object"))
        m.add_argument(f"--{kind}-classes", type=class_names, default=None, metavar="A,B,...",
                       help=f"the {kind} classes to keep (default: all)")
        m.add_argument(f"--{kind}-group-by-views", type=positive, default=None, metavar="K",
                       help=f"group the {kind} images by K contiguous ranges of their views "
                            "(the pose column, else file order), for the grouped protocol "
                            "when the set names no person or session")
    m.add_argument("--per-class", type=positive, default=None, metavar="N",
                   help="at most N images per class (default: all)")
    m.add_argument("--seed", type=seed, default=0, metavar="N",
                   help="seed of the per-class subsampling (default: 0)")
    m.add_argument("--out", required=True, metavar="OUT", help="the folder to write")
    m.add_argument("--copy", action="store_true", help="copy the images into OUT/images")
    m.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty OUT (replacing labels.csv and images/)")
    m.set_defaults(func=run)


def run(args) -> int:
    if args.gestures is None and args.objects is None:
        raise UsageError("give --gestures DIR and/or --objects DIR")
    inputs = [(f"--{kind}s", getattr(args, f"{kind}s")) for kind in ("gesture", "object")]
    refuse_input_overlap("--out", args.out, inputs, inside=True)
    parts = []
    for kind, column in (("gesture", 0), ("object", 1)):
        folder = getattr(args, f"{kind}s")
        if folder is None:
            continue
        if not Path(folder).is_dir():
            raise UsageError(f"--{kind}s {folder} does not exist or is not a folder")
        try:
            part = load_image_set(folder, columns=getattr(args, f"{kind}_columns"))
        except ValueError as exc:
            raise RunError(str(exc)) from None
        wanted = getattr(args, f"{kind}_classes")
        if wanted is not None:
            have = set(part.targets[:, column]) - {""}
            missing = sorted(set(wanted) - have)
            if missing:
                raise UsageError(f"--{kind}-classes: {missing} not in {folder} "
                                  f"(it has {sorted(have)})")
            part = part.select(np.isin(part.targets[:, column], wanted))
        k = getattr(args, f"{kind}_group_by_views")
        if k is not None:
            try:
                part = group_by_views(part, k)
            except ValueError as exc:
                raise UsageError(f"--{kind}-group-by-views {k}: {exc}") from None
        parts.append(part)
    for kind, part in zip([k for k in ("gesture", "object") if getattr(args, f"{k}s")], parts):
        refuse_input_overlap("--out", args.out, image_set_inputs(part, f"--{kind}s"),
                             inside=True)
    try:
        mixed = mix_image_sets(parts, per_class=args.per_class, random_state=args.seed)
        labels = write_image_set(mixed, args.out, copy=args.copy, overwrite=args.overwrite)
    except (ValueError, OSError) as exc:
        raise RunError(str(exc)) from None
    print(f"wrote {labels}: {set_summary(mixed)}"
          + (" (images copied)" if args.copy else " (referring to the original images)"))
    return 0
