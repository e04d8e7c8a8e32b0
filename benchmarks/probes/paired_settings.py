"""One method under two settings on the same seeds, seed by seed: env steps to a score, the final
score and the stability, for each split. Reads two suite result folders (``<results>/<env>/<method>/seed<S>.json``),
A (the baseline) and B; a seed counts where both have a result.

Made for settings that leave the training alone and change what is measured (the evaluation's
latent noise: the same training, scored another way), where the pairs differ by the setting
alone; for settings that change the training it pairs runs of the same seed, which are other runs.

    python benchmarks/probes/paired_settings.py A_DIR B_DIR --env toy1d --method stable [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from stable_metarl.utils.io import atomic_write_json

SPLITS = ("test", "ood")
THRESHOLDS = ("0.9", "0.95")


def measures(result: dict) -> dict[str, float]:
    """Per split: env steps to each threshold (inf if never), the final score and the stability."""
    out = {}
    for split in SPLITS:
        r = result[split]
        for t in THRESHOLDS:
            steps = r["time_to_threshold"][t]["env_steps"]
            out[f"{split}_steps_to_{t}"] = math.inf if steps is None else float(steps)
        out[f"{split}_final"] = float(r["final"])
        out[f"{split}_stability"] = float(r["stability"])
    return out


def paired(a_dir: Path, b_dir: Path, env: str, method: str) -> dict:
    seeds = []
    for path in sorted((a_dir / env / method).glob("seed*.json")):
        other = b_dir / env / method / path.name
        if other.exists():
            a, b = json.loads(path.read_text()), json.loads(other.read_text())
            seeds.append({"seed": a["seed"], "a": measures(a), "b": measures(b)})
    if not seeds:
        raise SystemExit(f"no seed of {env}/{method} has a result in both {a_dir} and {b_dir}")
    summary = {}
    for key in seeds[0]["a"]:
        a = np.array([s["a"][key] for s in seeds])
        b = np.array([s["b"][key] for s in seeds])
        lower_is_better = "steps" in key
        better = (b < a) if lower_is_better else (b > a)
        worse = (b > a) if lower_is_better else (b < a)
        summary[key] = {
            "a_median": float(np.median(a)),
            "b_median": float(np.median(b)),
            "b_better": int(better.sum()),
            "tied": int(len(seeds) - better.sum() - worse.sum()),
            "b_worse": int(worse.sum()),
        }
    return {"a": str(a_dir), "b": str(b_dir), "env": env, "method": method, "seeds": seeds, "summary": summary}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("a", type=Path, help="the baseline's suite result folder")
    parser.add_argument("b", type=Path, help="the other setting's suite result folder")
    parser.add_argument("--env", required=True)
    parser.add_argument("--method", required=True)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    out = paired(args.a, args.b, args.env, args.method)

    def show(key: str, x: float) -> str:
        if "steps" in key:
            return "never" if math.isinf(x) else f"{x / 1000:g}k"
        return f"{x:.3f}"

    for key, s in out["summary"].items():
        pairs = ", ".join(f"{show(key, p['a'][key])}->{show(key, p['b'][key])}" for p in out["seeds"])
        print(
            f"{key}: median {show(key, s['a_median'])} -> {show(key, s['b_median'])}; B better on {s['b_better']}, "
            f"tied {s['tied']}, worse {s['b_worse']} ({pairs})"
        )
    if args.out:
        atomic_write_json(args.out, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
