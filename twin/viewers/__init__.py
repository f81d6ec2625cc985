"""What people look at: the Rerun scene (:mod:`.scene`), its layout (:mod:`.layout`) and the
Rerun program it is shown in (:mod:`.rerun_process`), a recording replayed into Rerun
(:mod:`.rrd`), the live Rerun viewer (:mod:`.live`) and the live Foxglove WebSocket
(:mod:`.foxglove_live`)."""
