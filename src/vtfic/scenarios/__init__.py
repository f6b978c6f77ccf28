"""The built-in scenarios: this package's YAML files (`vtfic.sim.scenario.builtin_names`), loaded by name
with `vtfic.sim.scenario.scenario` or `vtfic.sim.scenario.load_scenario`."""
