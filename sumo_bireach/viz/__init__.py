"""Drawing only: matplotlib figures of what it is handed (it never imports the runner)."""
