"""The physical limit: the best achievable average forward velocity (cm per control step).

The values are committed in `rlsnac/data/limits.json` (read by `rlsnac.core.limits_file`:
`known_limit(sim)`), so plots and training summaries can show fractions of the limit. The
searches that made them are the repository's tools/limit/ (`scripts/limit.py`), not part
of the package; what stays here replays the committed limits:

* `replay`: learned policies replayed under motor noise (`scripts/limit.py --replay`), and
  the records on file played again over their own seeds (`--remeasure`);
* `common`: what the replays and the searches share (the action table, seeds,
  mean +- s.e.).

This package imports none of its submodules, so `import rlsnac.experiments.limit` stays
light. The library never imports the CLI; where it rejects user input it raises
`rlsnac.core.errors.UsageError`.
"""
