"""Judging a finished run: metrics (:mod:`.metrics`), tracking along the plant's own surface
(:mod:`.tracking`), contact events (:mod:`.contact_events`), the H-infinity criterion of
eq. (21) (:mod:`.criterion`) and the one verdict function (:func:`.outcome.classify_log`)."""
