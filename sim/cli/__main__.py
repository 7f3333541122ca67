"""``python -m pin_dem.sim.cli``: the ``pin-dem`` command."""

from pin_dem.sim.cli.main import main

raise SystemExit(main())
