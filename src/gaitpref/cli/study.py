"""`gaitpref study`: the paper's simulation study (methods x tasks x n x seeds)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gaitpref.cli.checks import prepare_output_dir
from gaitpref.errors import ConfigError


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


def _setting(text: str) -> tuple[str, str]:
    """NAME=VALUE, both stripped (the value is coerced by the setting's declared type)."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), value.strip()


def _settings(pairs, cls, flag: str) -> dict:
    """Overrides for the frozen dataclass cls, each name checked against its fields and its
    value coerced by the field's declared type (gaitpref.config.coerce)."""
    import dataclasses
    import typing

    from gaitpref.config import coerce

    kinds = typing.get_type_hints(cls)
    out = {}
    for name, value in pairs or ():
        if name not in kinds:
            raise ConfigError(f"{flag}: {name!r} is not a setting; expected one of {', '.join(kinds)}")
        kind = kinds[name]
        if typing.get_origin(kind) is tuple or dataclasses.is_dataclass(kind):  # one flag: one value
            what = "tuple" if typing.get_origin(kind) is tuple else kind.__name__
            raise ConfigError(f"{flag}: {name} takes a {what}, got {value!r}")
        out[name] = coerce(value, kind, name, flag)
    try:
        cls(**out)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{flag}: {exc}") from None
    return out


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tasks", default="paper",
                        help="'paper' (the paper's five, default), 'dev' (the 26-task development "
                             "benchmark) or a tasks TOML file")
    parser.add_argument("--methods", default="lgpl,pl,l2r,lpl,top1",
                        help="some of lgpl, lgpl-refine, pl, l2r, lpl, top1")
    parser.add_argument("--n", type=_int_list, default=(4, 8, 12), help="ranked trajectories, e.g. 4,8,12")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--backend", default="offline", choices=["offline", "openai"])
    parser.add_argument("--noise", type=float, default=0.0, help="oracle mistake rate (pairwise orders flipped)")
    parser.add_argument("--rationality", type=float, default=None,
                        help="Bradley-Terry oracle with this rationality instead of a perfect one")
    parser.add_argument("--seconds", type=float, default=10.0, help="rollout length")
    parser.add_argument("--jobs", type=int, default=None,
                        help="parallel worker processes on this machine (default 1: this process); "
                             "with --ray alone, the local cluster's CPUs")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run the cells as Ray tasks: on a local cluster started for the run "
                             "(no ADDRESS), or on the running cluster at ADDRESS (its head's "
                             "HOST:PORT, or auto; run the study on one of its machines)")
    parser.add_argument("--policy", default="controller", choices=["controller", "learned"],
                        help="policy the rollouts run (default: the gait controller)")
    parser.add_argument("--cache", type=Path, default=None, metavar="DIR",
                        help="keep every rollout under DIR and reuse it (studies at other noise "
                             "levels, or after a change to learning, simulate only what is new; "
                             "about 0.35 MB a rollout)")
    parser.add_argument("--prior-setting", type=_setting, action="append", metavar="NAME=VALUE",
                        help="override an offline-prior setting (gaitpref.language.offline."
                             "PriorSettings), e.g. gait_cover=last for the old candidate rule")
    parser.add_argument("--refine-setting", type=_setting, action="append", metavar="NAME=VALUE",
                        help="override a refine setting (gaitpref.preference.refine.RefineSettings), "
                             "e.g. radius=2")
    parser.add_argument("--learn-setting", type=_setting, action="append", metavar="NAME=VALUE",
                        help="override a learning setting (gaitpref.preference.learner.LearnConfig), "
                             "e.g. likelihood=pl for Plackett-Luce over each whole ranking")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from gaitpref.executor import check_ray_address, make_executor

    if args.ray is not None:
        check_ray_address(args.ray, args.jobs)  # a second's check, before the models load
    from gaitpref.language.offline import PriorSettings
    from gaitpref.preference.learner import LearnConfig
    from gaitpref.preference.refine import RefineSettings
    from gaitpref.study.report import headline, plot_mse, summary_markdown
    from gaitpref.study.runner import StudyConfig, run_study
    from gaitpref.study.tasks import load_tasks

    tasks = load_tasks(args.tasks)  # validated before any work starts
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    if not 0.5 <= args.seconds <= 60:
        raise ConfigError(f"--seconds must be in [0.5, 60], got {args.seconds}")
    config = StudyConfig(methods=methods, n_values=tuple(args.n), seeds=args.seeds,
                         backend=args.backend, noise=args.noise, rationality=args.rationality,
                         seconds=args.seconds, jobs=1 if args.jobs is None else args.jobs,
                         policy=args.policy, cache=args.cache,
                         prior=_settings(args.prior_setting, PriorSettings, "--prior-setting"),
                         refine=_settings(args.refine_setting, RefineSettings, "--refine-setting"),
                         learn=_settings(args.learn_setting, LearnConfig, "--learn-setting"))
    from gaitpref.preference.oracle import OracleUser

    OracleUser(tasks[0].omega, rationality=config.rationality, mistake_rate=config.noise)  # checks both
    prepare_output_dir(args.out, "--out")
    start = time.perf_counter()
    with make_executor(args.ray, args.jobs) as executor:
        if args.ray is not None:
            print(f"study: cells run on {executor.describe()}", file=sys.stderr, flush=True)
        rows = run_study(tasks, config, args.out, progress=not args.no_progress, executor=executor)
        if executor.where:
            spread = ", ".join(f"{node[:8]} {count}" for node, count in executor.where.most_common())
            print(f"study: groups per Ray node: {spread}", file=sys.stderr, flush=True)
    elapsed = time.perf_counter() - start
    wanted = {(t.name, m, n, s) for t in tasks for m in methods for n in config.n_values for s in range(config.seeds)}
    rows = [r for r in rows if (r["task"], r["method"], int(r["n"]), int(r["seed"])) in wanted]
    names = [t.name for t in tasks]
    chooser = (f"Bradley-Terry chooser, rationality {config.rationality:g}" if config.rationality
               else "perfect chooser")
    title = (f"gaitpref simulation study ({config.backend} backend, {config.policy} policy, oracle "
             f"noise {config.noise:g}, {chooser})")
    (args.out / "summary.md").write_text(summary_markdown(rows, methods, config.n_values, names, title))
    plot_mse(rows, methods, config.n_values, names, args.out / "mse.png")
    print(f"study: {len(rows)} cells in {elapsed:.0f} s -> {args.out}/results.csv, summary.md, mse.png")
    n_head = 4 if 4 in config.n_values else min(config.n_values)
    h = headline(rows, n=n_head)  # deployed-omega MSE, mean over tasks and seeds
    print(" ".join(f"{m}_mse_n{n_head}={h[m]:.4f}" for m in ("lgpl", "pl", "l2r", "top1", "lgpl-refine")
                   if m in h))
    return 0
