"""One run of the twin: the processes it starts and watches, and the same services in one
process.

- :mod:`.launch`: ``twin launch``, its console summary;
- :mod:`.supervisor`: one run: router, start-up, liveness, the clock loop, outcome; with
  :mod:`.children` (the processes it starts), :mod:`.restarts` (the loss policy),
  :mod:`.clock` (grants and acknowledgements) and :mod:`.liveness` (hung or stopped);
- :mod:`.summary`: the run summary from the last health reports;
- :mod:`.inproc`: the same services stepping in one process (campaigns).
"""
