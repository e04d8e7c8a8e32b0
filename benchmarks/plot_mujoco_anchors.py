"""Our cheetah-vel test-return curves against the logged PEARL and CEMRL runs (the anchors).

Each ``--curve LABEL=METRICS`` is a run's ``metrics.jsonl`` (or a copy of it) or a suite result
(``benchmarks/results/suite/cheetah-vel/<method>/seed<S>.json``); the anchors are the
CEMRL authors' logged runs (3 seeds each; docs/benchmarks.md), drawn as labelled points with the
seeds' range.

    python benchmarks/plot_mujoco_anchors.py --curve "STABLE (= TIGR-style), seed 10=FILE" \\
        --curve "oracle, seed 10=FILE" --out benchmarks/results/mujoco_pilot/cheetah_vel_anchors.png
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from stable_metarl.utils.io import atomic_write_bytes  # noqa: E402

#: cheetah-vel test returns of the logged runs: env steps -> the three seeds' returns
ANCHORS = {
    "PEARL (logged, after 2 exploration episodes)": {
        250_000: (-107, -127, -121),
        500_000: (-35.4, -38.6, -36.8),
        1_000_000: (-35.8, -35.1, -33.3),
        2_000_000: (-33.0, -34.0, -31.8),
    },
    "CEMRL (logged, zero-shot)": {
        250_000: (-33, -38, -36),
        500_000: (-27.2, -28.9, -60.8),
        1_000_000: (-29.2, -31.5, -24.3),
        2_000_000: (-20.3, -23.8, -16.3),
    },
}


def read_curve(path: Path, split: str = "test") -> tuple[list[int], list[float]]:
    """(env steps, test returns) of a run's ``metrics.jsonl`` or of a suite result (``seed<S>.json``);
    ``split="test_protocol"``: PEARL's returns after its exploration episodes."""
    if path.suffix == ".json":
        result = json.loads(path.read_text())
        return list(result["eval_env_steps"]), list(result[split]["return_curve"])
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    evals = [r for r in rows if f"eval/{split}_return" in r]
    return [r["env_steps"] for r in evals], [r[f"eval/{split}_return"] for r in evals]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--curve", action="append", default=[], metavar="LABEL=METRICS")
    parser.add_argument(
        "--protocol-curve",
        action="append",
        default=[],
        metavar="LABEL=METRICS",
        help="a PEARL run's returns after its exploration episodes, as the logged PEARL's are",
    )
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    if not args.curve and not args.protocol_curve:
        parser.error("expected at least one --curve or --protocol-curve")
    fig, ax = plt.subplots(figsize=(7, 4.2))
    curves = [("--curve", item, "test") for item in args.curve]
    curves += [("--protocol-curve", item, "test_protocol") for item in args.protocol_curve]
    for flag, item, split in curves:
        label, sep, path = item.rpartition("=")
        if not sep or not label:
            parser.error(f"{flag} {item!r}: expected LABEL=METRICS")
        steps, returns = read_curve(Path(path), split)
        if not steps:
            parser.error(f"{flag} {item!r}: {path} has no evaluations")
        ax.plot(steps, returns, marker=".", label=label)
    for (name, points), marker in zip(ANCHORS.items(), ("s", "D"), strict=True):
        xs = sorted(points)
        mids = [sum(points[x]) / 3 for x in xs]
        lows = [m - min(points[x]) for m, x in zip(mids, xs, strict=True)]
        highs = [max(points[x]) - m for m, x in zip(mids, xs, strict=True)]
        ax.errorbar(xs, mids, yerr=[lows, highs], fmt=marker, capsize=3, linestyle="none", label=name)
    ax.axhline(-36, color="grey", linewidth=0.8, linestyle=":")
    ax.set_xscale("log")
    ax.set_xlabel("env steps")
    ax.set_ylabel("test return (200-step episodes)")
    ax.set_title("cheetah-vel: our runs against the logged anchors (seed range as bars)")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=120)
    plt.close(fig)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(args.out, png.getvalue())
    return 0


if __name__ == "__main__":
    sys.exit(main())
