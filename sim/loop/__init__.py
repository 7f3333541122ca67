"""The closed loop: :func:`.run.simulate` is the one dispatcher over the backends (the Python
loop, its clear ``reference`` twin, the compiled loop of :mod:`.compiled`); every backend
writes the :class:`.runlog.RunLog` and returns the :class:`.runlog.RunResult` of :mod:`.runlog`,
the one module they share (no backend imports the dispatcher)."""
