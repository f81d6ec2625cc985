"""The runtime every service process uses: the step loop, clock protocol, watchdog and resume
(:mod:`.runner`), the shared command line (:mod:`.options`), the command that starts a
service (:mod:`.command`), input checks (:mod:`.input_gate`) and on-disk table caches
(:mod:`.cache`)."""
