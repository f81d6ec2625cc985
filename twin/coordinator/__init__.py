"""One run of the twin: the processes it starts and watches, and the same services in one
process.

- :mod:`.launch`: ``twin launch``, its console summary;
- :mod:`.supervisor`: one run: the clock loop, lost services, outcome; with :mod:`.startup`
  (router, endpoint file, the children up), :mod:`.children` (the processes it starts),
  :mod:`.restarts` (the loss policy), :mod:`.clock` (grants and acknowledgements),
  :mod:`.presence` (tokens and links), :mod:`.liveness` (hung or stopped) and :mod:`.drills`;
- :mod:`.summary`: the run summary from the last health reports;
- :mod:`.inproc`: the same services stepping in one process (campaigns).
"""
