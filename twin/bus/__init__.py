"""The transport: a Zenoh session for one twin (:mod:`.session`), its endpoint files
(:mod:`.endpoints`), its Zenoh configuration and TLS (:mod:`.config`), who may publish what
(:mod:`.trust`), the embedded router (:mod:`.router`), and a process's signals
(:mod:`.process`). Knows the contract, nothing of services or runs."""
