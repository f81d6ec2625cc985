"""Every ``twin`` subcommand: :mod:`.main` (the entry point and ``launch``, ``service``,
``replay``), :mod:`.info` (``info``, ``recover``), :mod:`.check` (its watch
:mod:`.check_watch`, its verdicts :mod:`.check_verdicts`), :mod:`.catenary`, :mod:`.play`,
:mod:`.secure`, :mod:`.analysis` (``tables``, ``figures``, ``report``), :mod:`.campaign`,
:mod:`.mavlink`."""
