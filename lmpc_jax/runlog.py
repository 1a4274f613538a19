"""A run's record: the metrics log (JSONL + CSV), the closing validation check and the
closing summary of `lmpc train`."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from lmpc_jax.train import TrainConfig

import csv
import io
import json
import math
import os
import sys
import time

#: the fields of every row of metrics.jsonl (lmpc train writes more: all numbers)
ROW_KEYS = ("iteration", "wall_s")
#: fields a row needs when it has the key: the slope curriculum's limit is widened on the
#: logged share of perturbed rollouts that fell (`curriculum.next_limit`)
NEEDED_WITH = {"slope_limit_deg": ("falls_perturbed",)}
#: the largest metrics.jsonl read (bytes): some 500 000 iterations
MAX_METRICS_BYTES = 16 * 2**24
#: what a line of metrics.jsonl must be (the end of the error messages)
ROW_FORMAT = "each line is a JSON object of numbers with 'iteration' and 'wall_s'"


class MetricsFileError(ValueError):
    """A metrics.jsonl that cannot be used (one line naming the file, the line and what is
    wrong): bad input, exit 2."""


def _brief(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def row_problem(row) -> str | None:
    """What is wrong with a parsed line of metrics.jsonl, or None: a JSON object whose
    values are numbers (NaN allowed for the metrics), with an iteration (a whole number
    >= 1) and wall_s (seconds, finite and >= 0)."""
    if not isinstance(row, dict):
        kind = {list: "an array", str: "a string", type(None): "null", bool: "a boolean"}
        return f"is {kind.get(type(row), 'a number')}, not a JSON object"
    need = [*ROW_KEYS, *(k for key, ks in NEEDED_WITH.items() if key in row for k in ks)]
    missing = [k for k in dict.fromkeys(need) if k not in row]
    if missing:
        return f"lacks {', '.join(map(repr, missing))}"
    for key, value in row.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{key!r} is {_brief(value)}, not a number"
        try:
            float(value)
        except OverflowError:
            return f"{key!r} is {_brief(value)}, beyond the range of a float"
    it, wall = row["iteration"], row["wall_s"]
    if not isinstance(it, int) or it < 1:
        return f"'iteration' is {_brief(it)}, not a whole number >= 1"
    if not (math.isfinite(wall) and wall >= 0):
        return f"'wall_s' is {_brief(wall)}, not a finite number of seconds >= 0"
    return None


def parse_metrics(data: bytes) -> tuple[list[dict], list[tuple[int, str]]]:
    """(rows, problems) of the bytes of a metrics.jsonl: the valid rows in order, and
    (line number, what is wrong) of each other non-empty line. A last line without its
    newline that is not JSON is a row being written (or cut short by a killed run): it is
    left out, not a problem (`_parse_line`)."""
    rows, problems = [], []
    lines = data.split(b"\n")
    for no, raw in enumerate(lines, 1):
        if not raw.strip():
            continue
        row, why = _parse_line(raw, last=no == len(lines))
        if why is not None:
            problems.append((no, why))
        elif row is not None:
            rows.append(row)
    return rows, problems


def _parse_line(raw: bytes, last: bool) -> tuple[dict | None, str | None]:
    """(row, None) for a valid non-empty line of metrics.jsonl, (None or the parsed value,
    what is wrong) for a damaged one, and (None, None) for a cut-off line: the `last`
    one (no newline after it) when it is not JSON for its syntax (a row being written, or
    cut short). Not UTF-8, a huge integer or deep nesting is damage, never a cut."""
    try:
        row = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        return None, "is not UTF-8 text"
    except json.JSONDecodeError as e:
        return None, None if last else f"is not valid JSON ({e.msg} at column {e.colno})"
    except (ValueError, RecursionError) as e:  # a huge integer, deep nesting
        return None, f"is not a valid JSON row ({type(e).__name__})"
    return row, row_problem(row)


def cut_off_bytes(data: bytes) -> int:
    """The length (bytes) of the cut-off last line of a metrics.jsonl's bytes that
    `parse_metrics` leaves out (`_parse_line`'s rule), 0 if there is none."""
    tail = data.rpartition(b"\n")[2]
    if not tail.strip():
        return 0
    return len(tail) if _parse_line(tail, last=True) == (None, None) else 0


def _problem_line(path: str, problems) -> str:
    """'metrics file PATH line N WHAT' of the first problem (and how many more)."""
    no, why = problems[0]
    more = f" (and {len(problems) - 1} more line(s))" if len(problems) > 1 else ""
    return f"metrics file {path!r} line {no} {why}{more}"


def read_metrics_file(path: str) -> tuple[list[dict], list[tuple[int, str]]]:
    """`parse_metrics` of the file `path` (a regular file of at most MAX_METRICS_BYTES,
    else MetricsFileError)."""
    return parse_metrics(_read_bytes(path))


def _read_bytes(path: str) -> bytes:
    from lmpc_jax.safeio import read_bytes

    return read_bytes(path, "metrics file", MetricsFileError, MAX_METRICS_BYTES)


def read_metrics(run_dir: str) -> list[dict]:
    """The rows of RUN_DIR/metrics.jsonl, each checked (`row_problem`): a damaged line is
    MetricsFileError naming the file, the line and what is wrong (one line, exit 2)."""
    path = os.path.join(run_dir, "metrics.jsonl")
    if os.path.exists(run_dir) and not os.path.isdir(run_dir):
        raise MetricsFileError(f"run folder {run_dir!r} is a file, not a folder")
    if not os.path.isdir(run_dir):
        raise MetricsFileError(f"run folder {run_dir!r} does not exist")
    if not os.path.exists(path):
        raise MetricsFileError(f"{run_dir!r} has no metrics.jsonl (is it a training run?)")
    rows, problems = read_metrics_file(path)
    if problems:
        raise MetricsFileError(f"{_problem_line(path, problems)}; {ROW_FORMAT}")
    if not rows:
        raise MetricsFileError(f"{path!r} holds no iterations yet")
    return rows


def set_aside(path: str) -> str:
    """Rename `path` to '<path>.damaged-<time>' (a free name); returns the new path."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    dst, n = f"{path}.damaged-{stamp}", 1
    while os.path.exists(dst):
        dst, n = f"{path}.damaged-{stamp}-{n}", n + 1
    os.rename(path, dst)
    return dst


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class MetricsLog:
    """Append-only JSONL + CSV metrics; on resume, rows past the checkpoint are dropped.

    A resumed run's metrics.jsonl with damaged lines (`parse_metrics`) is set aside as
    'metrics.jsonl.damaged-<time>', as a damaged checkpoint is, with one warning line
    (`log`); the run goes on with the file's valid rows. A cut-off last line (a row whose
    writing was interrupted) is dropped with one note line."""

    def __init__(self, run_dir: str, resume_from: int | None, log=_stderr):
        self.jsonl = os.path.join(run_dir, "metrics.jsonl")
        self.csv = os.path.join(run_dir, "metrics.csv")
        rows = []
        if resume_from is not None and os.path.exists(self.jsonl):
            data = _read_bytes(self.jsonl)
            found, problems = parse_metrics(data)
            if problems:
                aside = set_aside(self.jsonl)
                kept = sum(r["iteration"] <= resume_from for r in found)
                log(
                    f"warning: {_problem_line(self.jsonl, problems)}: set it "
                    f"aside as {aside}; the resumed run keeps its {kept} valid row(s) up "
                    f"to iteration {resume_from}"
                )
            elif cut := cut_off_bytes(data):  # (the file set aside above keeps it)
                log(
                    f"note: dropped a cut-off last line of {self.jsonl} ({cut} bytes) "
                    "written when the run was interrupted"
                )
            rows = [r for r in found if r["iteration"] <= resume_from]
        self.rows = rows
        self._rewrite()

    def _rewrite(self):
        from lmpc_jax.safeio import atomic_write

        atomic_write(self.jsonl, "".join(json.dumps(r) + "\n" for r in self.rows))
        self._write_csv()

    def _write_csv(self):
        from lmpc_jax.safeio import atomic_write

        text = io.StringIO()
        if self.rows:
            w = csv.DictWriter(text, fieldnames=list(self.rows[0]), extrasaction="ignore")
            w.writeheader()
            w.writerows(self.rows)
        atomic_write(self.csv, text.getvalue(), fsync=False)

    def append(self, row: dict):
        self.rows.append(row)
        with open(self.jsonl, "a") as f:
            f.write(json.dumps(row) + "\n")
        self._write_csv()


def validation_check(cfg: TrainConfig, robot, params) -> dict:
    """Success rate and mean distance of `params` on the run's validation worlds: held out
    from training (the TUNE seed of lmpc_jax.protocol), random tracks up to the steepest
    training slope with segments of 1-3 m, the run's randomisation, episodes of the
    training length, MuJoCo C."""
    from lmpc_jax import protocol
    from lmpc_jax.stats import evaluate_many

    slope = max([abs(s) for s in cfg.tracks.slopes_deg] + [0.0])
    out = evaluate_many(
        robot,
        params,
        cfg.validation_episodes,
        protocol.tune_seed(),
        cfg.ars.episode_seconds,
        random_tracks=(slope, 1.0, 3.0),
        randomize=cfg.randomize,
    )
    return {k: out[k] for k in ("success_rate", "success_ci95", "mean_distance_m", "episodes")}


def summary(cfg: TrainConfig, rows: list[dict], policy_path: str, wall_s: float, check=None) -> str:
    """The closing lines of a training: the seed's (iteration 1) and the final iteration's
    unperturbed policy (reward, distance, falls from metrics.jsonl), their success on the
    held-out validation worlds (`check`, from `validation_check`), time, where things are."""
    lines = [f"trained {cfg.robot} in {wall_s:.0f} s: {cfg.run_dir}"]
    if rows:
        first, last = rows[0], rows[-1]

        def line(label, r):
            return (
                f"  {label:<22} reward {r.get('reward_policy', float('nan')):9.1f}   "
                f"distance {r.get('distance_policy', float('nan')):6.2f} m   "
                f"falls {r.get('falls_policy', float('nan')):4.2f}"
            )

        lines.append(line("seed (iteration 1):", first))
        lines.append(line(f"final (iteration {last['iteration']}):", last))
        lines.append(
            f"  (unperturbed policy on {cfg.ars.tracks_per_direction} training track(s) per "
            f"iteration of {cfg.ars.episode_seconds:g} s)"
        )
    if check:
        n = check["seed"]["episodes"]
        lines.append(
            f"  validation ({n} held-out episodes of {cfg.ars.episode_seconds:g} s, random "
            f"tracks, {cfg.randomize or 'nominal'} world):"
        )
        for k in ("seed", "final"):
            c = check[k]
            lo, hi = c["success_ci95"]
            lines.append(
                f"    {k:<6} success {c['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]   "
                f"mean distance {c['mean_distance_m']:.2f} m"
            )
    curves = os.path.join(cfg.run_dir, "metrics.csv")
    lines.append(f"  curves: {curves} (lmpc plot {cfg.run_dir} draws them)")
    lines.append(f"policy exported to {policy_path}")
    return "\n".join(lines)
