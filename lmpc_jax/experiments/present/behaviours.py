"""Behaviours, presented: the Markdown table from the saved JSON.

    python -m experiments.present --experiments behaviours [--robots rabbit]

Reads `<out>.json` written by `lmpc_jax.experiments.behaviours` (its "rows") and writes
`<out>.md`; no simulation.
"""

from __future__ import annotations

from lmpc_jax.experiments._common import write_text


def markdown(rows) -> str:
    head = (
        "| behaviour | backend | joint-noise seed | seconds | fell | distance (m) "
        "| largest excursion (m) | max pitch (deg) | passed |\n"
        "|---|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {r['behaviour']} | {r['backend']} | {r['seed'] if r['seed'] is not None else '-'} "
        f"| {r['seconds']:g} | {'yes' if r['fell'] else 'no'} | {r['distance_m']:+.3f} "
        f"| {r['excursion_m']:.3f} | {r['max_abs_pitch_deg']:.2f} "
        f"| {'yes' if r['passed'] else '**no**'} |\n"
        for r in rows
    )
    return head + body


def write(doc: dict, out: str, robot_name: str | None = None) -> list[str]:
    """`<out>.md` from the saved results `doc` (the JSON of
    `lmpc_jax.experiments.behaviours.run`: command, rows). Returns the paths."""
    rows = doc["rows"]
    name = robot_name or doc.get("robot") or (rows[0]["robot"] if rows else "?")
    write_text(out + ".md", f"# Behaviours ({name})\n\n`{doc['command']}`\n\n{markdown(rows)}")
    return [out + ".md"]
