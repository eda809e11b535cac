"""Campaign reports: statistics with intervals and tests (:mod:`.stats`), tables, plots and the
Markdown/HTML/JSON report of a run folder (:mod:`.build`)."""

from offroad_sim.eval.report.build import build_report

__all__ = ["build_report"]
