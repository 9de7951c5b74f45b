"""Writing results: rows to CSV, and a headless pyplot."""

import csv
import io
from pathlib import Path


def write_csv(path: Path, rows: list[dict]) -> bool:
    """Rows (dicts with the same keys) as a CSV file with a header; a file that already holds them is left
    as it is (a rerun with nothing new changes no file). Returns whether the file was written."""
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return write_text(path, text.getvalue())


def write_text(path: Path, text: str) -> bool:
    """``text`` as the file ``path``, unless it already holds it (its time kept). Returns whether it was
    written."""
    path = Path(path)
    if path.exists() and path.read_bytes() == text.encode():
        return False
    with open(path, "w", newline="") as f:
        f.write(text)
    return True


def append_csv(path: Path, rows: list[dict]) -> None:
    """Rows appended to a ``write_csv`` file (created with its header if new). Rows with columns the file
    lacks rewrite it with the new columns added (empty in the rows before), so no cell lands under
    another column's header."""
    path = Path(path)
    columns = list(dict.fromkeys(k for row in rows for k in row))
    if path.exists():
        with open(path, newline="") as f:
            before = csv.DictReader(f)
            header = before.fieldnames or []
            if set(columns) - set(header):
                old = list(before)
                header = header + [c for c in columns if c not in header]
                with open(path, "w", newline="") as out:
                    writer = csv.DictWriter(out, fieldnames=header)
                    writer.writeheader()
                    writer.writerows(old)
        columns = header
    new = not path.exists()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        if new:
            writer.writeheader()
        writer.writerows(rows)


def read_csv(path: Path) -> list[dict]:
    """The rows of a ``write_csv`` file of numbers, as dicts of floats (None where a cell is empty)."""
    with open(path, newline="") as f:
        return [{k: float(v) if v != "" else None for k, v in row.items()} for row in csv.DictReader(f)]


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
