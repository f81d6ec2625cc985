"""The running twin: what every process of it shares, and the supervisor that starts them.

- :mod:`~twin.runtime.bus`: the Zenoh layer (sessions, the embedded router, pinning, caches);
- :mod:`~twin.runtime.service`: the service base class (inputs, outputs, clock, health);
- :mod:`~twin.runtime.input_gate` and :mod:`~twin.runtime.validate`: decode and check input;
- :mod:`~twin.runtime.scenario`: scenario files, validated;
- :mod:`~twin.runtime.checkpoint`: a service's state as named floats;
- :mod:`~twin.runtime.process` and :mod:`~twin.runtime.liveness`: child processes;
- :mod:`~twin.runtime.launch`: ``twin launch``, its console summary;
- :mod:`~twin.runtime.supervisor`: one run: router, start-up, liveness, the clock loop, outcome;
  with :mod:`~twin.runtime.children` (the processes it starts), :mod:`~twin.runtime.restarts`
  (the loss policy) and :mod:`~twin.runtime.clock` (grants and acknowledgements);
- :mod:`~twin.runtime.summary`: the run summary from the last health reports;
- :mod:`~twin.runtime.inproc`: the same services stepping in one process (campaigns).
"""
