"""The hand-centring cue: how often it tells a shifted hand the right way back, raw vs HOG.

Both presets (the paper's raw windows, the recommended HOG model) are trained on the
built-in synthetic set (130 gestures + 60 grasps, seed 0).  Held-out hands (``--frames``
gesture windows of a second synthetic set, ``--seed``, default 1) are placed in a frame
padded by 24 px with their edges and shifted by each offset of ``--shift`` pixels (both
signs across, both along, the four diagonals; the window is the frame's centre at scale
1, so frame pixels are window pixels); :class:`~vplnet.live.CentringSearch`
(``max_shift=4``) then looks for the hand.  A cue has the **right sign** when the signs of
both its components equal those of the shift (0 for 0: "move it left" for a hand shifted
right, no word about up-down).  The unshifted row is the share told "hand centred".

Each model runs twice on the same frames: with the cue's rule today (``min_axis_gain``
0.12, a component kept only when dropping it costs clearly more error) and with the plain
minimum of the error (``min_axis_gain=0``, the rule before issue 21), so the table holds its
own baseline.  One numba thread (as in the loop: one window batch at a time).

    python benchmarks/bench_centring.py [--frames 60] [--seed 1] [--shift 4]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from vplnet import make_classifier
from vplnet.data import Window, make_hand_camera_set
from vplnet.live import CentringSearch

PAD = 24


def shifted(img, dx, dy):
    """The window ``img`` off centre by (dx, dy) in a frame padded with its edges."""
    return np.roll(np.roll(np.pad(img, PAD, mode="edge"), dy, axis=0), dx, axis=1)


def right_sign_rates(search, frames, offsets):
    """offset -> share of frames whose cue has the offset's signs on both axes."""
    out = {}
    for dx, dy in offsets:
        got = np.array([(c.dx, c.dy) for c in (search.search(shifted(f, dx, dy))
                                                for f in frames)])
        out[dx, dy] = float(((np.sign(got[:, 0]) == np.sign(dx))
                             & (np.sign(got[:, 1]) == np.sign(dy))).mean())
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=60, help="held-out hands (default 60)")
    p.add_argument("--seed", type=int, default=1, help="seed of the held-out set (default 1)")
    p.add_argument("--shift", type=int, default=4, help="shift in pixels (default 4, <= 4)")
    args = p.parse_args(argv)
    if not 1 <= args.shift <= 4:
        p.error(f"--shift {args.shift}: expected 1..4 (the search looks 4 px each way)")
    s = args.shift
    offsets = [(0, 0), (s, 0), (-s, 0), (0, s), (0, -s), (s, s), (-s, s), (s, -s), (-s, -s)]
    data = make_hand_camera_set(130, 60, random_state=0)
    frames = [np.round(img * 255).astype(np.uint8) for img in
              make_hand_camera_set(args.frames, 0, random_state=args.seed).images]
    numba.set_num_threads(1)
    window = Window(rect=(PAD, PAD, 81, 59))
    rows = []
    for preset in ("paper", "recommended"):
        model = make_classifier(preset, random_state=0).fit(data.X, data.targets)
        for gain in (0.0, 0.12):
            t = time.perf_counter()
            rates = right_sign_rates(CentringSearch(model, window, max_shift=4,
                                                    min_axis_gain=gain), frames, offsets)
            rows.append((preset, gain, rates, time.perf_counter() - t))
    print(f"right sign of the cue, {args.frames} held-out synthetic hands (seed {args.seed}), "
          f"shifts of {s} px; models trained on the synthetic set (seed 0)")
    head = " ".join(f"{f'{dx:+d},{dy:+d}':>7}" for dx, dy in offsets)
    print(f"{'model':<13}{'min_axis_gain':>14}  {head}   {'across':>6} {'along':>6} {'diag':>6}")
    for preset, gain, rates, secs in rows:
        across = np.mean([rates[s, 0], rates[-s, 0]])
        along = np.mean([rates[0, s], rates[0, -s]])
        diag = np.mean([rates[o] for o in offsets[5:]])
        cells = " ".join(f"{rates[o]:>7.2f}" for o in offsets)
        print(f"{preset:<13}{gain:>14g}  {cells}   {across:>6.2f} {along:>6.2f} {diag:>6.2f}"
              f"   ({secs:.0f} s)")
    print("(+dx: hand right of centre; +dy: low in the image; the 0,0 column is the share "
          "told 'hand centred')")


if __name__ == "__main__":
    main()
