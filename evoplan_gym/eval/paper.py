"""The paper's shield tables, quoted, to print beside ours (``evoplan compare --paper``).

Numbers are copied from the EvoPlan paper, not measured here: HA-VLN-CE ``val_unseen``
(N = 1839 paired episodes per row; Table "Full SCAND-mined preference shield results" and the
per-cause table) and Bench2Drive (Table "Full nuPlan-mined rule shield results"). HA-VLN's
collision flag never counts a human walking into a standing agent, so its CT is comparable with
our **agent-initiated** CT (``CT-agent``), not with our recorded CT.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PAPER_ROWS", "paper_markdown", "paper_rows"]

_SOURCE = {
    "evoplan/CrowdNav-v0": "HA-VLN-CE val_unseen, N = 1839 paired episodes per row",
    "evoplan/Driving-v0": "Bench2Drive, nuPlan-mined rule shield, alpha sweep",
}

#: env id -> the paper's rows: CrowdNav (policy, shield, SR %, CT %, ΔSR and ΔCT in pp with
#: their 95% CI, avoidable and trajectory-crossing contacts off -> on); Driving (config, DS,
#: RC, Coll, RL, Infr, Vetoes, Succ).
PAPER_ROWS: dict[str, list[dict[str, Any]]] = {
    "evoplan/CrowdNav-v0": [
        {"policy": "PointNav (DD-PPO)", "shield": "off", "SR": 58.7, "CT": 38.1},
        {
            "policy": "PointNav (DD-PPO)",
            "shield": "on, alpha 0.05",
            "SR": 57.6,
            "CT": 18.5,
            "dSR": (-1.1, -2.9, 0.7),
            "dCT": (-19.6, -22.0, -17.2),
            "CT_cut": -0.51,
            "avoidable": (241, 44),
            "trajectory_crossing": (455, 297),
        },
        {"policy": "MLP (BC)", "shield": "off", "SR": 32.1, "CT": 30.1},
        {
            "policy": "MLP (BC)",
            "shield": "on, alpha 0",
            "SR": 32.7,
            "CT": 5.2,
            "dSR": (0.6, -0.7, 2.0),
            "dCT": (-24.9, -27.2, -22.6),
            "CT_cut": -0.83,
            "avoidable": (209, 14),
            "trajectory_crossing": (344, 81),
        },
    ],
    "evoplan/Driving-v0": [
        {"config": "unshielded", "DS": 62.96, "RC": 69.2, "Coll": 14, "RL": 13, "Infr": 20,
         "Vetoes": 0, "Succ": 32},
        {"config": "alpha 0 (strict)", "DS": 65.61, "RC": 67.2, "Coll": 4, "RL": 3, "Infr": 7,
         "Vetoes": 7784, "Succ": 30},
        {"config": "alpha 0.05", "DS": 65.10, "RC": 67.3, "Coll": 5, "RL": 6, "Infr": 9,
         "Vetoes": 7807, "Succ": 30},
        {"config": "alpha 0.10", "DS": 65.37, "RC": 67.6, "Coll": 5, "RL": 6, "Infr": 9,
         "Vetoes": 8047, "Succ": 31},
        {"config": "alpha 0.20", "DS": 65.07, "RC": 67.9, "Coll": 9, "RL": 5, "Infr": 12,
         "Vetoes": 7041, "Succ": 31},
        {"config": "alpha 0.30", "DS": 66.20, "RC": 67.8, "Coll": 4, "RL": 4, "Infr": 6,
         "Vetoes": 8552, "Succ": 31},
        {"config": "alpha 0.50", "DS": 64.85, "RC": 67.6, "Coll": 9, "RL": 7, "Infr": 13,
         "Vetoes": 10157, "Succ": 31},
    ],
}  # fmt: skip


def paper_rows(env_id: str) -> dict[str, Any] | None:
    """The paper's rows for ``env_id`` with where they come from, or ``None`` if it has none."""
    if env_id not in PAPER_ROWS:
        return None
    return {"source": _SOURCE[env_id], "quoted": True, "rows": PAPER_ROWS[env_id]}


def _ci(value: tuple[float, float, float] | None) -> str:
    if value is None:
        return "-"
    delta, low, high = value
    return f"{delta:+.1f} [{low:+.1f}, {high:+.1f}]" + (" ns" if low <= 0 <= high else "")


def _pair(value: tuple[int, int] | None) -> str:
    if value is None:
        return "-"
    off, on = value
    return f"{off} → {on} ({100 * (on - off) / off:+.0f}%)"


def paper_markdown(env_id: str) -> str:
    """The paper's rows for ``env_id`` as a Markdown table marked as quoted ('' if none)."""
    quoted = paper_rows(env_id)
    if quoted is None:
        return ""
    if env_id == "evoplan/CrowdNav-v0":
        head = ["policy", "shield", "SR%", "CT%", "ΔSR pp [95% CI]", "ΔCT pp [95% CI]"]
        head += ["CT cut", "avoidable", "trajectory crossing"]
        rows = [
            [
                r["policy"],
                r["shield"],
                f"{r['SR']:.1f}",
                f"{r['CT']:.1f}",
                _ci(r.get("dSR")),
                _ci(r.get("dCT")),
                "-" if "CT_cut" not in r else f"{100 * r['CT_cut']:+.0f}%",
                _pair(r.get("avoidable")),
                _pair(r.get("trajectory_crossing")),
            ]
            for r in quoted["rows"]
        ]
        note = (
            "The paper's CT never counts a human walking into a standing agent: compare it "
            "with CT-agent above."
        )
    else:
        head = ["config", "DS", "RC", "Coll", "RL", "Infr", "Vetoes", "Succ"]
        rows = [[r["config"], *(str(r[key]) for key in head[1:])] for r in quoted["rows"]]
        note = "Bench2Drive's routes and its Qwen2.5-VL driver, not our Driving-v0 routes."
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return (
        f"**the paper (quoted, not measured here: {quoted['source']})**\n\n"
        + "\n".join(lines)
        + f"\n\n{note}\n"
    )
