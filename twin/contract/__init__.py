"""What every process of the twin agrees on: the keys and services (:mod:`.topology`), the
messages (:mod:`.msgs`), the scenario (:mod:`.scenario`), how a message is checked
(:mod:`.validate`), a service's state as named floats (:mod:`.checkpoint`) and the shared
defaults (:mod:`.defaults`). Above physics; below everything that moves bytes."""
