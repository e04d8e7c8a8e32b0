"""The Ray Tune backend: Optuna's samplers through ``OptunaSearch``, ASHA early stopping, trials
spread over a local Ray or an existing cluster (``address``). Optional: ``pip install
'stable-metarl[ray]'``.

Each Ray trial runs ``run_trial`` exactly as the local backend does (one run directory per seed
under ``SWEEP_DIR/trials/<ray trial id>``) and reports the seed-mean score after every
evaluation, which ASHA uses to stop the weakest trials. Rerunning the same command restores the
Tuner from ``SWEEP_DIR/ray`` and retries trials that errored or were interrupted.
"""

from __future__ import annotations

import copy
from pathlib import Path

from stable_metarl.sweep.space import base_values
from stable_metarl.sweep.study import SweepSpec, make_sampler
from stable_metarl.sweep.trial import run_trial
from stable_metarl.utils.io import atomic_write_text, strict_dumps


def run_ray_sweep(spec: SweepSpec, *, address: str | None = None, cpus: int | None = None) -> dict:
    try:
        import ray
        from ray import tune
        from ray.tune.schedulers import ASHAScheduler
        from ray.tune.search.optuna import OptunaSearch
    except ImportError as err:
        raise RuntimeError(
            "--backend ray needs Ray Tune: pip install 'stable-metarl[ray]' (ray[tune] and optuna)"
        ) from err

    spec.check()
    sweep_dir = spec.sweep_dir.resolve()
    sweep_dir.mkdir(parents=True, exist_ok=True)
    base = copy.deepcopy(spec.base)
    base.train.threads = 1  # one CPU per trial
    params, seeds, split = spec.params, list(spec.seeds), spec.split
    epochs = base.train.epochs

    def trainable(config: dict) -> None:
        trial_dir = sweep_dir / "trials" / tune.get_context().get_trial_id()

        def report(score: float, epoch: int) -> bool:
            if epoch < epochs:  # the last evaluation is reported with the objective, below
                tune.report({"score": score, "epoch": epoch})
            return False  # ASHA stops the trial from outside

        result = run_trial(base, dict(config), seeds, trial_dir, split=split, report=report)
        tune.report({"score": result.objective, "epoch": epochs, "objective": result.objective, "peak": result.peak})

    sampler = make_sampler(spec, 0)  # the same samplers as the local backend
    first = base_values(params, spec.base) if spec.baseline and spec.sampler != "grid" else None
    search = OptunaSearch(
        space={p.key: p.distribution() for p in params},
        metric="score",
        mode="max",
        sampler=sampler,
        points_to_evaluate=[first] if first else None,
    )
    scheduler = ASHAScheduler(
        time_attr="epoch",
        metric="score",
        mode="max",
        max_t=epochs,
        grace_period=max(1, epochs // 4),
        reduction_factor=2,
    )
    if not ray.is_initialized():
        ray.init(address=address, num_cpus=None if address else cpus, include_dashboard=False, log_to_driver=False)
    path = sweep_dir / "ray"
    if tune.Tuner.can_restore(str(path)):
        tuner = tune.Tuner.restore(str(path), trainable=trainable, resume_errored=True)
    else:
        tuner = tune.Tuner(
            tune.with_resources(trainable, {"cpu": 1}),
            tune_config=tune.TuneConfig(search_alg=search, scheduler=scheduler, num_samples=spec.trials),
            run_config=tune.RunConfig(name="ray", storage_path=str(sweep_dir)),
        )
    grid = tuner.fit()
    rows = []
    for r in grid:
        m = r.metrics or {}
        rows.append(
            {
                "trial_id": m.get("trial_id"),
                "params": {p.key: (r.config or {}).get(p.key) for p in params},
                "objective": m.get("objective"),
                "last_score": m.get("score"),
                "peak": m.get("peak"),
                "epochs": m.get("epoch"),
                "error": None if r.error is None else str(r.error),
                "stopped_early": r.error is None and m.get("objective") is None,  # by ASHA
            }
        )
    finished = [r for r in rows if r["objective"] is not None]
    summary = {
        "backend": "ray",
        "sampler": spec.sampler,
        "objective": f"mean over seeds of the last-20%-of-evaluations {spec.split} score",
        "seeds": seeds,
        "params": [p.key for p in params],
        "trials": rows,
    }
    if finished:
        summary["best"] = max(finished, key=lambda r: r["objective"])
    atomic_write_text(Path(sweep_dir) / "sweep.json", strict_dumps(summary, indent=2, default=str))
    return summary
