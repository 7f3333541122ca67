"""What a run is made of, before it runs: the scenario as data (:mod:`.scenario`), its
tolerances, uncertainty, disturbance, sensors and workspace, and :func:`.build.build`, which
wires a scenario into a nominal model, a plant, a constraint, a reference and a controller."""
