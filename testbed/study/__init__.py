"""The study: comparison, claims ledger, figures, report and the one-command reproduction."""
