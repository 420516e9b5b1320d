"""Experiments: predictors × policies sweeps, paired comparisons, per-action results, the
learned-policy forecast comparison and the reports (markdown, plots, HTML) of a run."""
