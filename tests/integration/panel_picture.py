"""The README's picture of the dashboard's reward row: the same PromQL as the Grafana panels, read
from a real Prometheus over its HTTP API (query_range) and drawn with matplotlib (Grafana itself
cannot be installed on our machines). Used by test_observability when AMPRL_PANELS_PNG is set."""

from __future__ import annotations

import json
import time
import urllib.parse
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def save_reward_panels(prom: str, run_id: str, out: Path, minutes: float = 30.0) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dash = json.loads((REPO / "deploy" / "grafana" / "dashboards" / "amprl.json").read_text())
    row = [p for p in dash["panels"] if p["type"] != "row"][:4]  # the Rewards row
    end = time.time()
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.2))
    for ax, p in zip(axes, row):
        for t in p["targets"]:
            expr = t["expr"].replace("$run_id", run_id).replace("$__rate_interval", "20s")
            q = urllib.parse.urlencode({"query": expr, "start": end - 60 * minutes, "end": end, "step": 2})
            with urllib.request.urlopen(f"{prom}/api/v1/query_range?{q}", timeout=10) as r:
                res = json.loads(r.read())["data"]["result"]
            for s in res:
                ts = [float(v[0]) - float(s["values"][0][0]) for v in s["values"]]
                ax.plot([x / 60 for x in ts], [float(v[1]) for v in s["values"]], lw=1.2, label=s["metric"].get("role", ""))
        ax.set_title(p["title"], fontsize=10)
        ax.set_xlabel("minutes")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"amprl dashboard, Rewards row — run {run_id} (PromQL of the panels, from Prometheus)", fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
