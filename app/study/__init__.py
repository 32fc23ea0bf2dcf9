"""The study with real participants: protocol, questionnaires, rows, state machine, report,
panel."""
