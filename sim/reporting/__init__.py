"""What a run leaves behind: run directories (:mod:`.outputs`), atomic file writes
(:mod:`.io`), figures (:mod:`.figures`) and the paper's reproduction, ``pin-dem paper``
(:mod:`.paper`)."""
