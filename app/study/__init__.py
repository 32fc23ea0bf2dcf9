"""The study with real participants: protocol, questionnaires, rows, schedule, progress, state
machine, view, blinding, panel, report and dry run (docs/study.md)."""
