"""Generators of the documentation's reference pages: the CLI from the parser (:mod:`.cli`),
the scenario keys from the dataclasses (:mod:`.scenario_keys`), and the generated-block
helpers they share (:mod:`.block`). Each has ``--write PAGE`` and a test that fails when the
page is stale."""
