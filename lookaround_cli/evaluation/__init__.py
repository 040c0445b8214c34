"""Detection metrics and reports.

- :func:`lookaround_cli.evaluation.coco_eval.evaluate_boxes`: box mAP@50 / mAP@[.5:.95], per class.
- :func:`lookaround_cli.evaluation.label_quality.label_quality`: pseudo-label precision/recall at IoU 0.5.
- :func:`lookaround_cli.evaluation.report.write_report`: JSON + Markdown + PNG plots.
"""
