"""The built-in scenarios: this package's YAML files (:func:`vtfic.sim.scenario.builtin_names`), loaded by name
with :func:`vtfic.sim.scenario.scenario` or :func:`vtfic.sim.scenario.load_scenario`."""
