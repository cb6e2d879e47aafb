"""Reports: finished run and sweep folders in; report.html, its charts, results.csv and
comparisons between two folders out."""
