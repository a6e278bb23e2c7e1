"""The ``export`` step: the run directory's files (outputs.py), the HTML report (report.py), both written
atomically from the units' typed results by run_dir.py."""
from rigor.pipeline.export.report import ReportInputs
from rigor.pipeline.export.run_dir import (RunResults, collect_results, export_outputs, simulated_notice,
                                          write_run_report)

__all__ = ["ReportInputs", "RunResults", "collect_results", "export_outputs", "simulated_notice",
           "write_run_report"]
