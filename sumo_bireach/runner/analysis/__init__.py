"""What the rows say: summary.csv, table.md, statistics, figures, collision kinds; ``report``."""
