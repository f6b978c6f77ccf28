"""vtfic.sim — simulation: scenarios and how to build a run from one (:mod:`.scenario`), running them
(:mod:`.api`, :mod:`.runner`, the compiled loops of :mod:`.compiled`), injected faults (:mod:`.faults`) and
run directories (:mod:`.results`)."""
