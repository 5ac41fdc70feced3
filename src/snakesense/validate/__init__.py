"""Validation of the shape algorithm: the paper's HIL method against an independent virtual
model (snakesense.validate.hil), its reports and figures (snakesense.validate.report)."""
