"""vtfic.report: reports formatted from results and run directories already written (the reproduction's
report.md and report.html, the leaderboard, a sweep's or a tune's summary, ``vtfic compare``) and their figures.
Never runs a simulation."""
