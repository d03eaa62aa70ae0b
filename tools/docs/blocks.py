"""The generated blocks of the docs (`<!-- generated: NAME ARG... -->`): `BLOCKS`.

Each block is a function of the committed data (`tools.docs.numbers.load_data`)
and its arguments; `scripts/docs.py` writes its text between the markers. The tables of
a comparison and of the ablation come from the same functions that write
`renders/compare_<sim>.md` and `renders/ablation_nac-robust.md`, so a page and a
committed table cannot disagree.

Part of the workshop (tools/), not of the package.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from rlsnac.sims.registry import SIMULATORS
from tools.docs import stats

NOT_MEASURED = "not yet measured"


def _sims(d: dict, *parts: str) -> list[str]:
    """The simulators of `SIMULATORS` with committed data in every `d[part]`, in order."""
    return [s for s in SIMULATORS if all(s in d[part] for part in parts)]


def _label(sim: str) -> str:
    return SIMULATORS[sim].label or sim


def timing(x, _d) -> str:
    if x.get("value") is None:
        return NOT_MEASURED
    v = float(x["value"])
    return f"{v:.3g}" if v < 1000 else f"{v:,.0f}"


def _ms(v: dict, digits: int = 3) -> str:
    return f"{v['mean']:.{digits}f} ± {v['std']:.{digits}f}"


def block_fig1_results(d: dict) -> str:
    """The paper's two learners at 20k steps, both simulators (the README's first table)."""
    rows = [("RLS-NAC, paper's parameters (λ = 0.5)", "", "nac"),
            ("RLS-NAC, λ = 0.9 (otherwise the paper's)", "_lam0.9", "nac"),
            ("SGA, our tuned defaults", "", "sga")]  # fmt: skip
    sims = [s for s in _sims(d, "limits") if all(f"{s}{t}" in d["fig1"] for _, t, _ in rows)]
    lim = {s: d["limits"][s]["limit"] for s in sims}
    best = {s: max((d["fig1"][f"{s}{t}"]["final_velocity"][a]["mean"], (t, a))
                   for _, t, a in rows)[1] for s in sims}  # fmt: skip
    out = ["| learner | " + " | ".join(f"{_label(s)} | % of limit" for s in sims) + " |",
           "| --- |" + " --- | --- |" * len(sims)]  # fmt: skip
    for label, tag, algo in rows:
        cells = []
        for s in sims:
            v = d["fig1"][f"{s}{tag}"]["final_velocity"][algo]
            text = _ms(v)
            cells += [f"**{text}**" if best[s] == (tag, algo) else text,
                      f"{100 * v['mean'] / lim[s]:.0f} %"]  # fmt: skip
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    out.append(
        "| best achievable (limit) | " + "".join(f"{lim[s]:.3f} | | " for s in sims).rstrip()
    )
    return "\n".join(out) + "\n"


def block_compare_headline(d: dict) -> str:
    """The model-based learner, nac-robust and PPO at 5k / 20k / 100k steps, steps to 90 %
    and the regret over the first 20k steps, both simulators (means over trials); bold where
    a learner is ahead of both others (`_lead`: each probability of improvement's 95 %
    interval above 0.5), not merely highest."""
    sims = _sims(d, "compare")
    labels = {"mbie": "mbie (model-based)", "nac-robust": "nac-robust", "ppo": "PPO (swept)"}
    keys = [k for k in labels if all(k in d["compare"][s]["learners"] for s in sims)]
    cols = ("5000", "20000", "100000", "reach", "regret")
    out = ["| | at 5k | at 20k | at 100k | steps to 90 % | regret to 20k, m |",
           "| --- | --- | --- | --- | --- | --- |"]  # fmt: skip

    def cell(k: str, s: str, c: str) -> tuple[np.ndarray, bool, str]:
        """(the trials, lower is better, the text of the mean) of one cell."""
        v = d["compare"][s]["learners"][k]
        if c == "reach":
            return _reach(d, s, k), True, f"{v['steps_to_90pct']['median'] / 1000:.1f}k"
        if c == "regret":
            return np.array(v["regret_20k"]["per_trial"]), True, f"{v['regret_20k']['mean']:.0f}"
        return _at(d, s, k, step=int(c)), False, f"{v['at'][c]['mean']:.3f}"

    lead = {}
    for s in sims:
        for c in cols:
            lower = cell(keys[0], s, c)[1]
            lead[s, c] = _lead({k: cell(k, s, c)[0] for k in keys}, lower)
    for k in keys:
        parts = []
        for c in cols:
            texts = [f"**{cell(k, s, c)[2]}**" if lead[s, c] == k else cell(k, s, c)[2]
                     for s in sims]  # fmt: skip
            parts.append(" / ".join(texts))
        out.append(f"| {labels[k]}, {' / '.join(map(_label, sims))} | " + " | ".join(parts)
                   + " |")  # fmt: skip
    out.append("")
    out.append(
        "Steps to 90 %: the median. Bold: ahead of both others (each probability of "
        "improvement's 95 % interval above 0.5)."
    )
    return "\n".join(out) + "\n"


def block_compare_table(d: dict, sim: str) -> str:
    """The committed comparison's table (`rlsnac.experiments.comparison.table`)."""
    from rlsnac.experiments.comparison import table

    return table(d["compare"][sim])


def block_ablation_table(d: dict) -> str:
    """The committed ablation's table (`rlsnac.experiments.ablation.format_cell`)."""
    from rlsnac.experiments.ablation import format_cell

    rows = d["ablation"]["rows"]
    cols = list(rows[0]["cells"])
    lines = ["| learner | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for r in rows:
        cells = [format_cell(r["cells"][c]) for c in cols]
        lines.append(f"| {r['label'].strip()} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def block_sweep_grid(d: dict, name: str, row: str, col: str, *fixed: str) -> str:
    """A sweep CSV as a `row` × `col` grid of mean ± std (FIXED: `key=value` filters);
    bold where the best cell is; "(n/10 ok)" where trials stopped."""
    rows = d["sweep"][name]
    for f in fixed:
        k, v = f.split("=")
        rows = [r for r in rows if float(r[k]) == float(v)]
    rs = sorted({float(r[row]) for r in rows})
    cs = sorted({float(r[col]) for r in rows})
    cell = {(float(r[row]), float(r[col])): r for r in rows}
    best = max(rows, key=lambda r: float(r["final_velocity_mean"]))
    out = [f"| {row} \\ {col} | " + " | ".join(f"{c:g}" for c in cs) + " |",
           "|---|" + "---|" * len(cs)]  # fmt: skip
    for rv in rs:
        cells = []
        for cv in cs:
            r = cell.get((rv, cv))
            if r is None:
                cells.append("")
                continue
            text = f"{float(r['final_velocity_mean']):.3f} ± {float(r['final_velocity_std']):.3f}"
            text = text.replace("-0.000", "−0.000").replace("-", "−")
            if r is best:
                text = f"**{text}**"
            if r["trials_ok"] != r["trials"]:
                text += f" ({r['trials_ok']}/{r['trials']} ok)"
            cells.append(text)
        out.append(f"| {rv:g} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def block_limits_table(d: dict) -> str:
    """The best achievable velocity of each simulator (robot.md's table)."""
    k, m = d["limits"]["kinematic"], d["limits"]["mujoco"]
    rep = m["replays"]

    def pm(r: dict) -> str:
        return f"{r['noisy']:.4f} ± {r['noisy_se']:.4f}"

    greedy = [key for key in rep if key.endswith("_greedy")]
    learned = [key for key in rep if key.startswith("learned_") and key not in greedy]
    replays = "; ".join(
        [f"{key.removeprefix('learned_')} {pm(rep[key])}" for key in learned]
        + [f"{key.removeprefix('learned_').removesuffix('_greedy')} greedy {pm(rep[key])}"
           for key in greedy]
    )  # fmt: skip
    # MuJoCo's logistic search is on file only when it ran under the pinned MuJoCo
    # (scripts/limit.py --sim mujoco --update-limits); the learned replays always are. The
    # open-loop cycle search was retired: its values are history (docs/history.md).
    searched = "best_logistic" in m
    engine = ", ".join(f"{n} {v}" for n, v in m["engine_versions"].items())
    not_searched = f"not searched under {engine}"
    lines = [
        "| | kinematic | MuJoCo |",
        "| --- | --- | --- |",
        f"| noise-free, best cycle | {k['limit_noise_free']:.5f} (exact: Karp's max-mean "
        f"cycle; a {len(k['noise_free_cycle'])}-step cycle) | {not_searched} (the cycle "
        "search of mujoco 4.0.1: docs/history.md) |",
        f"| with ε ~ U[−4°, 4°] | **{k['limit_noisy']:.4f}** (average-reward value iteration, "
        f"{min(k['settings']['resolutions_deg'])}° grid); its policy simulated: "
        f"{k['limit_noisy_simulated']:.5f} | "
        + (
            f"best logistic θ {m['best_logistic']:.4f}; "
            f"its threshold version {rep['best_threshold']['noisy']:.4f}; "
            if searched
            else ""
        )
        + f"learned policies replayed ({engine}): {replays} |",
        f"| best in the paper's policy class (logistic, \\|θ\\| ≤ 100) | "
        f"{k['limit_logistic']:.4f} (cross-entropy search) | "
        + (f"{m['best_logistic']:.4f}" if searched else not_searched)
        + " |",
        f"| **the limit on file** | **{k['limit']:.4f}** | **{m['limit']:.4f}** "
        f"(`{m['limit_source']}`) |",
    ]
    return "\n".join(lines) + "\n"


def block_cost_table(d: dict) -> str:
    """Seconds per 100k trial-steps of each learner in the committed comparisons."""
    t = d["timings"]
    sims = _sims(d, "compare")
    keys = list(d["compare"][sims[0]]["learners"])
    out = ["| learner | " + " | ".join(map(_label, sims)) + " | measured |",
           "| --- |" + " --- |" * (len(sims) + 1)]  # fmt: skip
    for k in keys:
        cells, when = [], set()
        for s in sims:
            e = t.get(f"compare.{s}.{k}")
            cells.append(NOT_MEASURED if e is None or e["value"] is None else f"{e['value']:.3g}")
            if e is not None and e.get("date"):
                when.add(e["date"])
        label = d["compare"][sims[0]]["learners"][k]["label"]
        out.append(f"| {label} | " + " | ".join(cells) + f" | {', '.join(sorted(when))} |")
    totals = []
    for s in sims:
        c = d["compare"][s]
        seconds = [None if (e := t.get(f"compare.{s}.{k}")) is None or e["value"] is None
                   else e["value"] * v["trials"] * c["steps"] / 100_000
                   for k, v in c["learners"].items()]  # fmt: skip
        known = sum(x for x in seconds if x is not None) / 60
        some = "" if None not in seconds else " (not all measured)"
        totals.append(f"{'≥ ' if some else ''}{known:.0f}{some}")
    out.append("| **the whole comparison, minutes** (each learner's trials × steps) | "
               + " | ".join(f"**{x}**" for x in totals) + " | |")  # fmt: skip
    return "\n".join(out) + "\n"


def block_timings_table(d: dict, prefix: str) -> str:
    """Every timing whose key starts with `prefix`: value, unit, what and date; the
    machine once below the table if the rows share it, else a letter per row and each
    machine once below (a machine line is longer than most rows), and each row named by
    its measurement alone, without its key (the long benchmark table, which must fit a
    page; its keys are the benchmark rows' slugs, tools/benchmark/report.py)."""
    rows = {k: e for k, e in d["timings"].items() if k.startswith(prefix)}
    machines = list(dict.fromkeys(e.get("machine") for e in rows.values()))
    shared = len(machines) == 1
    label = {m: chr(ord("A") + i) if i < 26 else f"M{i}" for i, m in enumerate(machines)}
    head = "| measurement | value | unit | date |" + ("" if shared else " machine |")
    out = [head, "| --- | --- | --- | --- |" + ("" if shared else " --- |")]
    for key, e in rows.items():
        name = f"{e.get('what') or key} (`{key}`)" if shared else e.get("what") or key
        cells = [name, timing(e, d), e.get("unit", ""), e.get("date") or ""]
        if not shared:
            cells.append(label[e.get("machine")])
        out.append("| " + " | ".join(cells) + " |")
    if shared and rows:
        m = machines[0]
        out += ["", f"Machine: {m}." if m else "Machine: not yet measured."]
    elif rows:
        out += [""] + [f"Machine {label[m]}: {m or 'not recorded'}.  " for m in machines]
        out[-1] = out[-1].rstrip()
    return "\n".join(out) + "\n"


def _source_line(d: dict, source: str) -> str:
    kind, _, name = source.partition("/")
    if kind == "timings":
        dates = sorted({e["date"] for e in d["timings"].values() if e.get("date")})
        span = dates[0] if len(dates) == 1 else f"{dates[0]} to {dates[-1]}"
        return f"renders/timings.json (measured {span})"
    if kind == "limits":
        s = d["limits"][name]["data"]
        return f"rlsnac/data/limits.json [{name}] of {s['date']} ({s['commit'][:7]})"
    if kind == "sweep":
        return f"renders/sweep_{name}.csv"
    obj = d["ablation"] if kind == "ablation" else d[kind][name]
    file = "ablation_nac-robust" if kind == "ablation" else f"{kind}_{name}"
    s = obj["data"]
    return f"renders/{file}.json of {s['date']} ({(s['commit'] or 'no commit')[:7]})"


def block_include(d: dict, name: str) -> str:
    """A committed table of renders/ (e.g. `sweep_sb3_kinematic.md`), as it is."""
    return (d["root"] / "renders" / name).read_text()


#: nac-robust's fields whose "off" value is not the paper learner's (NACConfig) field.
_ROBUST_OFF = {"reg": 0.0, "rbf": 0, "max_step": 0.0, "policy_rbf": 0, "solve_every": 1,
               "alpha_tau": 0.0}  # fmt: skip


def _field_docs(cls) -> dict[str, str]:
    """The attribute docstrings of a dataclass, read from its source."""
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    docs = {}
    for a, b in zip(body, body[1:], strict=False):
        if (
            isinstance(a, ast.AnnAssign)
            and isinstance(b, ast.Expr)
            and isinstance(b.value, ast.Constant)
        ):
            docs[a.target.id] = " ".join(str(b.value.value).split())
    return docs


def _paper_values() -> tuple[dict, dict]:
    """(nac-robust's defaults, the paper's value of each field or None)."""
    import dataclasses

    from rlsnac.learners.nac import NACConfig
    from rlsnac.learners.nac_robust import RobustNACConfig

    robust = {f.name: f.default for f in dataclasses.fields(RobustNACConfig)}
    paper_cfg = {f.name: f.default for f in dataclasses.fields(NACConfig)}
    paper = {k: paper_cfg.get(k, _ROBUST_OFF.get(k)) for k in robust}
    return robust, paper


def block_robust_defaults(d: dict) -> str:
    """nac-robust's fields: flag, default, the paper's value, and the field's docstring
    (`rlsnac/learners/nac_robust.py` `RobustNACConfig`: the one home of the defaults)."""
    from rlsnac.learners.nac_robust import RobustNACConfig

    robust, paper = _paper_values()
    docs = _field_docs(RobustNACConfig)
    out = ["| flag | default | the paper's | what |", "| --- | --- | --- | --- |"]
    for k, v in robust.items():
        p = "(none)" if paper[k] is None else f"{paper[k]:g}"
        what = docs.get(k, "").replace("|", "\\|")
        out.append(f"| `--{k.replace('_', '-')}` | {v:g} | {p} | {what} |")
    return "\n".join(out) + "\n"


def block_robust_off_command(d: dict) -> str:
    """The command that trains nac-robust with every departure off (the paper's algorithm
    at nac-robust's λ and α), from the dataclasses."""
    robust, paper = _paper_values()
    flags = [f"--{k.replace('_', '-')} {paper[k]:g}" for k, v in robust.items()
             if k not in ("lam", "alpha") and paper[k] is not None and paper[k] != v]  # fmt: skip
    return ("```bash\npython scripts/train.py --sim kinematic --algo nac-robust "
            + " ".join(flags) + "   # every departure off\n```\n")  # fmt: skip


def block_data_line(d: dict, *sources: str) -> str:
    """The page's data, each with the date and the code commit that produced it."""
    return ("*Numbers on this page are generated from " + "; ".join(
        _source_line(d, s) for s in sources) + " by `python scripts/docs.py`.*\n")  # fmt: skip


#: NAME -> (data, *ARGS) -> the block's text.


# --- comparative claims, with their intervals (tools.docs.stats) -------------------------

#: The budgets the comparatives compare at (steps; multiples of the curves' spacing).
BUDGETS = (1000, 2000, 5000, 20_000, 100_000)


def _failed_as_zero(values) -> np.ndarray:
    """Trials as an array; a failed trial (its critic overflowed; None or NaN) counts as
    0 cm/step: the trainer stops it, so it moves no more."""
    v = np.array([np.nan if x is None else x for x in values], dtype=float)
    return np.where(np.isfinite(v), v, 0.0)


def _at(d: dict, sim: str, key: str, *, step: int) -> np.ndarray:
    """Each trial's trailing 1,000-step velocity at `step` (the comparison's curves)."""
    every = d["compare"][sim]["curve_every"]
    return _failed_as_zero(curves(d, sim)[key][:, step // every - 1])


def curves(d: dict, sim: str) -> dict[str, np.ndarray]:
    """A committed comparison's curves (trials x points, `renders/compare_<sim>.npz`), read
    once per run of the generator and kept in `d["curves"]`."""
    kept = d.setdefault("curves", {})
    if sim not in kept:
        with np.load(d["root"] / "renders" / f"compare_{sim}.npz") as f:
            kept[sim] = {k: f[k] for k in f.files}
    return kept[sim]


def _reach(d: dict, sim: str, key: str) -> np.ndarray:
    """Each trial's steps to 90 % of the limit; a trial that never got there counts as the
    whole budget."""
    c = d["compare"][sim]
    got = c["learners"][key]["steps_to_90pct"]["per_trial"]
    return np.array([c["steps"] if x is None else x for x in got], dtype=float)


def _k(x: float) -> str:
    return f"{x / 1000:.0f}k" if x % 1000 == 0 else f"{x / 1000:.1f}k"


def _v(x: float) -> str:
    """A velocity, 3 decimals, never "-0.000"."""
    return f"{round(x, 3) + 0.0:.3f}"


def _lead(vals: dict[str, np.ndarray], lower: bool) -> str | None:
    """The learner better than every other one (each probability of improvement's interval
    above 0.5), if there is one."""
    best = (min if lower else max)(vals, key=lambda k: stats.iqm(vals[k]))
    ok = all(stats.separated(*_better(vals[best], vals[o], lower)[1:]) > 0
             for o in vals if o != best)  # fmt: skip
    return best if ok else None


def _better(x: np.ndarray, y: np.ndarray, lower_is_better: bool) -> tuple[float, float, float]:
    """P(a trial of x is better than one of y), with its interval."""
    if lower_is_better:
        x, y = -x, -y
    return stats.bootstrap_ci([x, y], stats.prob_improvement)


def _column(d, sim, keys, get, lower) -> tuple[dict, str | None, str]:
    """The IQM (interval) of each learner for one column; the learner separated from every
    other one (or None); the sentence that says so, or that none is."""
    vals = {k: get(k) for k in keys}
    cis = {k: stats.bootstrap_ci([v], stats.iqm) for k, v in vals.items()}
    order = sorted(keys, key=lambda k: cis[k][0], reverse=not lower)
    top, nxt = order[0], order[1]
    lead = _lead(vals, lower) == top
    pt, lo, hi = _better(vals[top], vals[nxt], lower)
    verdict = ("ahead of every other learner (each interval above 0.5)" if lead else
               "not separated from the next (its interval contains 0.5)" if
               stats.separated(lo, hi) == 0 else "ahead of the next, not of all")  # fmt: skip
    sentence = (
        f"{top} has the {'lowest' if lower else 'highest'} IQM; P({top} better than "
        f"{nxt}, the next) = {pt:.2f} ({lo:.2f}–{hi:.2f}): {verdict}"
    )
    return cis, top if lead else None, sentence


def block_comparatives(d: dict, sim: str) -> str:
    """Every learner of a comparison at each of `BUDGETS` and its steps to 90 % of the limit:
    the interquartile mean over trials with its 95 % stratified-bootstrap interval, bold
    where that learner is ahead of every other one (each probability of improvement's
    interval above 0.5); then, per column, who leads and by how much (rliable's statistics:
    `tools.docs.stats`)."""
    c = d["compare"][sim]
    keys = list(c["learners"])
    budgets = [b for b in BUDGETS if b <= c["steps"]]
    cols = [(f"at {_k(b)}", functools.partial(_at, d, sim, step=b), False, _v) for b in budgets]
    cols.append(("steps to 90 %", functools.partial(_reach, d, sim), True, _k))
    cells = {k: [] for k in keys}
    lines = []
    for name, get, lower, fmt in cols:
        cis, lead, sentence = _column(d, sim, keys, get, lower)
        for k in keys:
            m, lo, hi = cis[k]
            never = lower and lo >= c["steps"]
            text = "not reached" if never else f"{fmt(m)} ({fmt(lo)}–{fmt(hi)})"
            cells[k].append(f"**{text}**" if k == lead else text)
        lines.append(f"* {name}: {sentence}.")
    trials = len(c["learners"][keys[0]]["final_per_trial"])
    out = [f"| {_label(sim)}, IQM of {trials} trials (95 % CI) | "
           + " | ".join(n for n, *_ in cols) + " |",
           "| --- |" + " --- |" * len(cols)]  # fmt: skip
    out += [f"| {k} | " + " | ".join(cells[k]) + " |" for k in keys]
    note = (
        f"Velocity: the trailing {c['window']:,}-step mean, cm per control step; a trial "
        "that failed counts as 0 from then on (it moves no more); one that never reached "
        "90 % of the limit counts as the whole budget. Bold: ahead of every other learner."
    )
    return "\n".join(out) + "\n\n" + note + "\n\n" + "\n".join(lines) + "\n"


def _fig1_trials(d: dict, name: str, algo: str) -> np.ndarray:
    return _failed_as_zero(d["fig1"][name]["final_velocity"][algo]["per_trial"])


def block_fig1_verdict(d: dict) -> str:
    """RLS-NAC with λ = 0.9 against SGA at the end of Fig. 1, per simulator: the
    probability of improvement and the ratio of the spreads (std over trials), each with
    its 95 % stratified-bootstrap interval, and what they allow to be said."""
    out = []
    for sim in [s for s in SIMULATORS if f"{s}_lam0.9" in d["fig1"] and s in d["fig1"]]:
        x, y = _fig1_trials(d, f"{sim}_lam0.9", "nac"), _fig1_trials(d, sim, "sga")
        p, plo, phi = stats.bootstrap_ci([x, y], stats.prob_improvement)
        r, rlo, rhi = stats.bootstrap_ci(
            [x, y], lambda a, b: np.std(a, axis=-1, ddof=1) / np.std(b, axis=-1, ddof=1)
        )
        beats = {1: "faster than SGA", 0: "not separated from SGA", -1: "slower than SGA"}[
            stats.separated(plo, phi)
        ]
        spread = {1: "a wider spread", 0: "a spread not separated from SGA's",
                  -1: "a smaller spread"}[stats.separated(rlo, rhi, at=1.0)]  # fmt: skip
        out.append(
            f"* {_label(sim)}: {beats}, P(improvement) = {p:.2f} ({plo:.2f}–{phi:.2f}); "
            f"{spread}, std ratio {r:.2f} ({rlo:.2f}–{rhi:.2f})."
        )
    return "\n".join(out) + "\n"


BLOCKS: dict[str, Callable[..., str]] = {
    "fig1-results": block_fig1_results,
    "compare-headline": block_compare_headline,
    "comparatives": block_comparatives,
    "fig1-verdict": block_fig1_verdict,
    "compare-table": block_compare_table,
    "ablation-table": block_ablation_table,
    "sweep-grid": block_sweep_grid,
    "limits-table": block_limits_table,
    "cost-table": block_cost_table,
    "timings-table": block_timings_table,
    "data-line": block_data_line,
    "include": block_include,
    "robust-defaults": block_robust_defaults,
    "robust-off-command": block_robust_off_command,
}
