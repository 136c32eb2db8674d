"""A batch's report: DIR/report.jsonl (one record per job as it finishes, then the summary), the summary a
person reads at the end (done, skipped, failed, jobs/s, frames/s), and DIR/contact.png, every job's
thumbnail with its name, failed ones marked.

The report is written to a hidden temporary as records come and put in place when the batch ends, however
it ends (Ctrl-C included): a report is always whole."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from vkd20.atomic import remove_quietly, temporary_path

REPORT = "report.jsonl"
CONTACT = "contact.png"
THUMB = 128
MAX_TILES = 2500           # a contact sheet of more is cut there (its last tile says how many are left out)


class Report:
    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / REPORT
        self.tmp = temporary_path(self.path)
        self._file = open(self.tmp, "w", encoding="utf-8")
        self.records: list[dict] = []
        self.t0 = time.perf_counter()

    def add(self, record: dict) -> None:
        self.records.append(record)
        self._file.write(json.dumps(record, allow_nan=False, default=str) + "\n")
        self._file.flush()

    def summary(self, interrupted: bool = False, total: int | None = None) -> dict:
        seconds = time.perf_counter() - self.t0
        count = {s: sum(r["status"] == s for r in self.records) for s in ("done", "skipped", "failed")}
        frames = sum(r.get("frames", 0) for r in self.records if r["status"] == "done")
        rendered = count["done"] + count["failed"]
        return {"summary": {**count, "jobs": total if total is not None else len(self.records),
                            "not_run": (total - len(self.records)) if total is not None else 0,
                            "seconds": round(seconds, 3),
                            "jobs_per_second": round(rendered / seconds, 3) if seconds > 0 else None,
                            "frames_per_second": round(frames / seconds, 3) if seconds > 0 else None,
                            "interrupted": interrupted,
                            "failed_jobs": [f"{r['job']}: {r.get('error', '')}" for r in self.records
                                            if r["status"] == "failed"]}}

    def close(self, summary: dict) -> None:
        """The summary appended and the report put in place (called once, in a finally)."""
        try:
            self._file.write(json.dumps(summary) + "\n")
            self._file.close()
            os.replace(self.tmp, self.path)
        finally:
            if not self._file.closed:
                self._file.close()
            remove_quietly(self.tmp)


def summary_lines(summary: dict) -> list[str]:
    s = summary["summary"]
    rate = f", {s['jobs_per_second']:.2f} jobs/s, {s['frames_per_second']:.2f} frames/s" if s["seconds"] else ""
    lines = [f"batch: {s['done']} done, {s['skipped']} skipped, {s['failed']} failed"
             + (f", {s['not_run']} not run (interrupted)" if s["not_run"] else "")
             + f" in {s['seconds']:.1f} s{rate}"]
    lines += [f"failed: {name}" for name in s["failed_jobs"]]
    return lines


def write_contact_sheet(out_dir: Path, records: list[dict], order: list[str], store=None) -> Path | None:
    """DIR/contact.png: each job's image (an animation's first frame) as a thumbnail over its name, in job
    order; a failed job a red tile marked FAILED. Written atomically into out_dir (the images read from
    `store`, a URL's, where given); None without records."""
    from PIL import Image, ImageDraw

    from vkd20.atomic import atomic_write_bytes, png_bytes

    by_name = {r["job"]: r for r in records}
    names = [n for n in order if n in by_name]
    if not names:
        return None
    shown = names[:MAX_TILES]
    cols = max(1, math.ceil(math.sqrt(len(shown))))
    rows = math.ceil(len(shown) / cols)
    label = 14
    sheet = Image.new("RGB", (cols * THUMB, rows * (THUMB + label)), (24, 24, 28))
    draw = ImageDraw.Draw(sheet)
    for i, name in enumerate(shown):
        x, y = (i % cols) * THUMB, (i // cols) * (THUMB + label)
        rec = by_name[name]
        tile = _thumbnail(out_dir, rec["outputs"][0], store) if rec["status"] != "failed" and rec["outputs"] else None
        if tile is None:
            draw.rectangle([x + 2, y + 2, x + THUMB - 3, y + THUMB - 3], fill=(90, 16, 16), outline=(230, 40, 40))
            draw.line([x + 8, y + 8, x + THUMB - 9, y + THUMB - 9], fill=(230, 40, 40), width=3)
            draw.line([x + THUMB - 9, y + 8, x + 8, y + THUMB - 9], fill=(230, 40, 40), width=3)
            draw.text((x + 6, y + THUMB // 2 - 6), "FAILED" if rec["status"] == "failed" else "no image",
                      fill=(255, 220, 220))
        else:
            sheet.paste(tile, (x + (THUMB - tile.width) // 2, y + (THUMB - tile.height) // 2))
        text = name if len(name) <= 20 else "..." + name[-17:]
        draw.text((x + 3, y + THUMB + 1), text, fill=(230, 40, 40) if rec["status"] == "failed" else (220, 220, 220))
    if len(names) > len(shown):
        draw.text((4, sheet.height - label), f"... and {len(names) - len(shown)} more", fill=(255, 255, 0))
    path = Path(out_dir) / CONTACT
    import numpy as np

    atomic_write_bytes(path, png_bytes(np.asarray(sheet)))
    return path


def _thumbnail(out_dir: Path, name: str, store=None):
    import io

    from PIL import Image

    try:
        if store is not None and store.url:
            source = io.BytesIO(store.fs.cat_file(f"{store.root}/{name}"))
        else:
            source = Path(out_dir) / name
        with Image.open(source) as im:
            im.seek(0)                                # an animation's first frame
            tile = im.convert("RGB")
    except (OSError, ValueError, EOFError):
        return None
    tile.thumbnail((THUMB - 4, THUMB - 4))
    return tile
