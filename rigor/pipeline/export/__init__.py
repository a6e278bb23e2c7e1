"""The ``export`` step: the run directory's files (outputs.py), the HTML report (report.py), both written
atomically from the stage artifacts by run_dir.py."""
from rigor.pipeline.export.run_dir import export_outputs, simulated_notice, write_run_report

__all__ = ["export_outputs", "simulated_notice", "write_run_report"]
