"""What a sweep tells its callback after each finished configuration."""

from __future__ import annotations

import math
from dataclasses import dataclass

from vplnet.evaluation._results import ResultRow, percent

__all__ = ["SweepProgress"]

@dataclass(frozen=True)
class SweepProgress:
    """What a sweep's `callback` is told after each finished configuration.

    Attributes
    ----------
    row : ResultRow
        The configuration just finished.
    done, total : int
        Configurations finished (including those taken from the results file) and planned.
    resumed : int
        Configurations taken from the results file.
    elapsed : float
        Seconds since this run started.
    eta : float
        Estimated seconds left, from this run's rate; NaN before the first finished one.
    """

    row: ResultRow
    done: int
    total: int
    resumed: int
    elapsed: float
    eta: float

    def __str__(self):
        r = self.row
        rate = (self.done - self.resumed) / self.elapsed if self.elapsed > 0 else 0.0
        notes = ([f"{60 * rate:.1f}/min"] if rate > 0 else []) \
            + ([] if math.isnan(self.eta) else [f"ETA {_duration(self.eta)}"])
        notes = f"  ({', '.join(notes)})" if notes else ""
        return (f"[{self.done}/{self.total}] {r.describe()}: {percent(r.scene)} / "
                f"{percent(r.stability)}{notes}")


def _duration(seconds):
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


# ----------------------------------------------------------------------------------------
# the plan
