"""Every ``twin`` subcommand: :mod:`.main` (the entry point and ``launch``, ``service``,
``replay``), :mod:`.info` (``info``, ``recover``), :mod:`.check`, :mod:`.catenary`,
:mod:`.play`, :mod:`.secure`, :mod:`.analysis` (``tables``, ``figures``, ``report``),
:mod:`.campaign`, :mod:`.mavlink`."""
