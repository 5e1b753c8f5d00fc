"""The orchestrator: owns time and the plant, supervises the participants, writes the run (``berth run``)."""

SUPERVISED_ENV = "BERTH_SUPERVISED"
"""Set by the launcher (``orchestrator.__main__``) in the orchestrator process it runs and stands behind."""
