"""What the result rows say: summary.csv and table.md, their statistics, collision kinds."""
