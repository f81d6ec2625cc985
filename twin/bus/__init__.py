"""The transport: a Zenoh session for one twin (:mod:`.session`), its endpoint files
(:mod:`.endpoints`; read by :mod:`.lifecycle`), its Zenoh configuration and TLS
(:mod:`.config`), who may publish what (:mod:`.trust`), a process's signals
(:mod:`.lifecycle`, shared with the provider kit) and its children (:mod:`.process`). Knows
the contract, nothing of services or runs."""
