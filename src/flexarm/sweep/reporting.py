"""The report of a sweep's results (``flexarm sweep-report``): tables, plots, worst cases."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .._io import save_figure, write_csv, write_text
from ..errors import ConfigError
from .store import ResultsStore


def report(store: ResultsStore, out_dir: str | Path, worst: int = 10) -> dict[str, Any]:
    """Per column: median, 95th percentile and worst hub RMSE per link, failures; plots; worst cases.

    Writes ``summary.csv``, ``summary.md``, ``worst_cases.csv``,
    ``hub_rmse_distribution.png`` and ``rmse_vs_<parameter>.png`` to ``out_dir``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = store.rows()
    if not rows:
        raise ConfigError(f"{store.path}: no results yet")
    columns = json.loads(store.meta.get("columns", "[]")) or sorted({r["column"] for r in rows})
    by_col: dict[str, list[dict[str, Any]]] = {c: [r for r in rows if r["column"] == c] for c in columns}
    ok_rows = [r for r in rows if r["status"] == "ok"]
    n_links = len(json.loads(ok_rows[0]["metrics"])["hub_angle_rmse_deg"]) if ok_rows else 1
    table = []
    for c, rs in by_col.items():
        ok = [json.loads(r["metrics"])["hub_angle_rmse_deg"] for r in rs if r["status"] == "ok"]
        a = np.array(ok) if ok else np.zeros((0, n_links))
        entry: dict[str, Any] = {
            "column": c,
            "cases": len(rs),
            "failures": sum(r["status"] != "ok" for r in rs),
        }
        for j in range(a.shape[1] if a.size else 0):
            entry[f"link {j + 1} median (deg)"] = float(np.median(a[:, j]))
            entry[f"link {j + 1} p95 (deg)"] = float(np.percentile(a[:, j], 95))
            entry[f"link {j + 1} worst (deg)"] = float(a[:, j].max())
        table.append(entry)
    keys = list(dict.fromkeys(k for e in table for k in e))

    write_csv(out / "summary.csv", table, keys)
    md = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    md += [
        "| "
        + " | ".join(f"{e.get(k):.4g}" if isinstance(e.get(k), float) else str(e.get(k, "")) for k in keys)
        + " |"
        for e in table
    ]
    write_text(out / "summary.md", "\n".join(md) + "\n")
    # the worst cases, with the command that re-runs each alone
    src = store.meta.get("source", "SWEEP.toml")
    ranked = sorted(
        (r for r in rows if r["hub_rmse_max_deg"] is not None), key=lambda r: -r["hub_rmse_max_deg"]
    )
    failed = [r for r in rows if r["status"] != "ok"]
    worst_rows = [
        {
            "case_id": r["case_id"],
            "column": r["column"],
            "status": r["status"],
            "hub_rmse_max_deg": r["hub_rmse_max_deg"],
            "error": r["error"],
            "params": r["params"],
            "rerun": f"flexarm sweep {src} --case {r['case_id']}",
        }
        for r in failed + ranked[:worst]
    ]
    write_csv(
        out / "worst_cases.csv",
        worst_rows,
        ["case_id", "column", "status", "hub_rmse_max_deg", "error", "params", "rerun"],
    )
    figs = []
    fig, axes = plt.subplots(1, n_links, figsize=(5.5 * n_links, 4.5), sharey=True, squeeze=False)
    for j, ax in enumerate(axes[0]):
        data = [
            [json.loads(r["metrics"])["hub_angle_rmse_deg"][j] for r in by_col[c] if r["status"] == "ok"]
            for c in columns
        ]
        ax.boxplot([d if d else [np.nan] for d in data], tick_labels=columns, showfliers=True)
        ax.set_title(f"link {j + 1}: hub angle RMSE over {len(rows) // max(1, len(columns))} cases")
        ax.set_ylabel("deg")
        ax.grid(alpha=0.3)
        ax.tick_params(axis="x", rotation=20)
    save_figure(fig, out / "hub_rmse_distribution.png")
    figs.append("hub_rmse_distribution.png")
    params = sorted({k for r in rows for k in json.loads(r["params"]) if k != "noise_seed"})
    for p in params:
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for i, c in enumerate(columns):
            rs = [r for r in by_col[c] if r["status"] == "ok"]
            ax.scatter(
                [json.loads(r["params"])[p] for r in rs],
                [r["hub_rmse_max_deg"] for r in rs],
                s=8,
                alpha=0.6,
                color=f"C{i}",
                label=c,
            )
        ax.set_xlabel(f"{p} (factor of nominal or absolute, as the sweep file says)")
        ax.set_ylabel("hub RMSE, worse link (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save_figure(fig, out / f"rmse_vs_{p}.png")
        figs.append(f"rmse_vs_{p}.png")
    return {"table": table, "worst": worst_rows, "figures": figs, "markdown": "\n".join(md)}
