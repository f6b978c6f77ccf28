"""vtfic.sim — simulation: scenarios and how to build a run from one (`.scenario`), running them
(`.api`, `.runner`, the compiled loops of `.compiled`), injected faults (`.faults`) and
run directories (`.results`)."""
