"""Reports: ``report.md`` and ``report.html`` beside the outputs of ``evaluate``,
``ablate``, ``cosim``, ``sweep`` and ``batch`` (metrics of this run, the paper's
real-highD rows in a table of their own, figures, and the settings that produced them)."""
from .report import Report, md_table

__all__ = ["Report", "md_table"]
