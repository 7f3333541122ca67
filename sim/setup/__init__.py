"""What a run is made of, before it runs: the scenario as data (:mod:`.scenario`; its sections
in :mod:`.sections`, :mod:`.controller_config` and :mod:`.montecarlo_config`, read from plain
data by :mod:`.validate`), its tolerances, uncertainty, disturbance, sensors and workspace, and
:func:`.build.build`, which wires a scenario into a nominal model, a plant, a constraint, a
reference and a controller."""
