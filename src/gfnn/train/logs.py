"""Training logs: CSV (always, when there is an out dir), TensorBoard (optional), rich bar.

``<out>/train_log.csv`` has one row per log event with the columns of :data:`COLUMNS`:
``step`` (optimizer steps done), ``loss`` (mean data loss over the steps since the last row,
all ranks), ``l2`` (the L2 term's value after the last step's update), ``val_loss`` (empty when no
validation ran at that step), ``lr``, ``samples_per_s`` (global samples per second over the
window), ``wall_time`` (seconds of training, summed over resumed sessions) and ``smooth``
(the grid-smoothness term ``lambda_s * S`` at that step; empty when it is off). A log written
before the ``smooth`` column existed reads with ``smooth`` None, and a resume rewrites it with
the column.

On resume the CSV is cut back to the rows with ``step <=`` the checkpoint's step (the rows
after it are redone), so a killed and resumed run has the same rows as an uninterrupted one
(up to the timing columns).
"""

from __future__ import annotations

import csv
import io
import logging
import math
from pathlib import Path
from typing import Any, Iterable

from gfnn.fsutil import read_text
from gfnn.train.checkpoint import atomic_write_text

__all__ = ["COLUMNS", "CsvLog", "TensorBoardLog", "ProgressBar", "read_log", "val_curve"]

log = logging.getLogger("gfnn.train")

COLUMNS = ("step", "loss", "l2", "val_loss", "lr", "samples_per_s", "wall_time", "smooth")


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def read_log(path: str | Path) -> list[dict[str, float | None]]:
    """Rows of a train_log.csv as dicts of floats (``None`` for empty cells; ``step`` int).
    A torn last line (from a killed process) is ignored."""
    path = Path(path)
    if not path.exists():
        return []
    rows: list[dict[str, float | None]] = []
    text = read_text(path, error=ValueError, what="training log")   # names a non-UTF-8 file
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines = lines[:-1]
    for rec in csv.DictReader(io.StringIO("".join(lines))):
        try:
            row: dict[str, float | None] = {
                k: (None if rec.get(k) in ("", None) else float(rec[k])) for k in COLUMNS}
            row["step"] = int(row["step"])  # type: ignore[arg-type]
        except (TypeError, ValueError, OverflowError):   # a torn or hand-edited row (step inf)
            continue
        rows.append(row)
    return rows


def val_curve(folder: str | Path) -> list[tuple[int, float]]:
    """``(step, validation loss)`` pairs of a run folder's ``train_log.csv`` (empty without one)."""
    return [(int(r["step"]), float(r["val_loss"])) for r in read_log(Path(folder) / "train_log.csv")
            if r.get("val_loss") is not None]


class CsvLog:
    """Append-only CSV log; ``truncate_to(step)`` rewrites it atomically for a resume."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._fh = None

    def truncate_to(self, step: int) -> list[dict[str, float | None]]:
        rows = [r for r in read_log(self.path) if r["step"] <= step]  # type: ignore[operator]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([_fmt(r[k]) for k in COLUMNS])
        atomic_write_text(self.path, buf.getvalue())
        return rows

    def start_fresh(self) -> None:
        atomic_write_text(self.path, ",".join(COLUMNS) + "\n")

    def write(self, row: dict[str, Any]) -> None:
        if self._fh is None:
            self._fh = open(self.path, "a", encoding="utf-8", newline="")
        self._fh.write(",".join(_fmt(row.get(k)) for k in COLUMNS) + "\n")
        self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class TensorBoardLog:
    """Scalars to TensorBoard when ``torch.utils.tensorboard`` imports; otherwise a no-op
    that logs once why (the ``tensorboard`` package is not a dependency of gfnn)."""

    def __init__(self, log_dir: str | Path, enabled: bool, start_step: int = 0):
        """``start_step``: the step a run resumes from (0: a fresh start). A fresh start removes
        an earlier run's event files; a resume purges the events after ``start_step``, which the
        resumed run writes again (the CSV's rows are cut the same way)."""
        self.writer = None
        self.reason = "disabled in config"
        if not enabled:
            return
        try:
            from torch.utils.tensorboard import SummaryWriter  # guarded: optional
        except Exception as exc:  # ImportError, or a broken install
            self.reason = f"TensorBoard unavailable ({type(exc).__name__}: {exc}); CSV log only"
            log.warning(self.reason)
            return
        log_dir = Path(log_dir)
        if start_step == 0 and log_dir.is_dir():
            for old in log_dir.glob("events.out.tfevents.*"):
                old.unlink()
        self.writer = SummaryWriter(log_dir=str(log_dir), purge_step=int(start_step) + 1 if start_step else None)
        self.reason = ""

    def write(self, row: dict[str, Any]) -> None:
        if self.writer is None:
            return
        step = int(row["step"])
        for k in ("loss", "l2", "val_loss", "lr", "samples_per_s", "smooth"):
            v = row.get(k)
            if v is not None and not (isinstance(v, float) and math.isnan(v)):
                self.writer.add_scalar(f"train/{k}", float(v), step)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


class ProgressBar:
    """A rich progress bar over optimizer steps showing the latest loss (rank 0 only)."""

    def __init__(self, total: int, start: int, enabled: bool, description: str = "train"):
        self.progress = None
        self.task = None
        if not enabled:
            return
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeElapsedColumn, TimeRemainingColumn)

        self.progress = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TimeElapsedColumn(), TimeRemainingColumn(), TextColumn("{task.fields[info]}"),
        )
        self.progress.start()
        self.task = self.progress.add_task(description, total=total, completed=start, info="")

    def update(self, step: int, info: Iterable[tuple[str, float | None]] = ()) -> None:
        if self.progress is None:
            return
        text = "  ".join(f"{k} {v:.4g}" for k, v in info if v is not None)
        self.progress.update(self.task, completed=step, info=text)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
