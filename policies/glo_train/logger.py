"""Training logs: one row per update to progress.csv and progress.jsonl, a tqdm progress bar."""

from __future__ import annotations

import csv
import json
from pathlib import Path


class ProgressLog:
    """Appends update rows to ``out/progress.csv`` (columns fixed by the first row plus the
    evaluation columns ``eval_KEY`` of ``eval_keys``) and ``out/progress.jsonl`` (every key), and
    drives a progress bar over ``total`` environment steps when ``progress`` is set."""

    def __init__(self, out: Path, eval_keys, total: int, initial: int, progress: bool):
        self.out, self.eval_keys = Path(out), list(eval_keys)
        self.csv_file = open(self.out / "progress.csv", "a", newline="")
        self.writer = None
        self.bar = None
        if progress:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="step", dynamic_ncols=True, smoothing=0.05)

    def write(self, row: dict, steps: int, postfix: dict | None = None) -> None:
        """Logs one update's row and advances the bar by ``steps``."""
        if self.writer is None:
            names = [k for k in row if not k.startswith("eval_")] + [f"eval_{k}" for k in self.eval_keys]
            self.writer = csv.DictWriter(self.csv_file, fieldnames=names, extrasaction="ignore")
            if self.csv_file.tell() == 0:
                self.writer.writeheader()
        self.writer.writerow(row)
        self.csv_file.flush()
        with open(self.out / "progress.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")
        if self.bar is not None:
            self.bar.update(steps)
            if postfix:
                self.bar.set_postfix(**postfix)

    def close(self) -> None:
        """Closes the bar and the CSV file."""
        if self.bar is not None:
            self.bar.close()
        self.csv_file.close()


def postfix(row: dict) -> dict:
    """The progress bar's short summary of an update row."""
    out = {"ret": f"{row['episode_return']:.0f}", "served": f"{row['associated_mean']:.1f}", "arr": f"{row['arrived']:.2f}"}
    for k, name in (("approx_kl", "kl"), ("entropy", "ent"), ("epsilon", "eps"), ("td_loss", "td")):
        if k in row:
            out[name] = f"{row[k]:.3f}"
    return out
