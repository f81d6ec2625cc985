"""What people look at: the Rerun scene (:mod:`.scene`), a recording replayed into Rerun
(:mod:`.replay`), the live Rerun viewer (:mod:`.live`) and the live Foxglove WebSocket
(:mod:`.foxglove_live`)."""
