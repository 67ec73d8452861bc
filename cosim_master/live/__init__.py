"""The live view: a run's images, profile and traces in a browser while it goes (``--live``).

``cosim run ... --live [HOST:]PORT`` and ``cosim hil ... --live [HOST:]PORT`` serve a page
(loopback and a free port by default; the URL with its token is printed at the start).
The parts, one job each:

- :mod:`~cosim_master.live.session`: the server process around one run, and the
  runners' hook ``attach(execution) -> [observer]`` (Stop becomes ``request_stop``);
- :mod:`~cosim_master.live.observer`: the only code inside the run, a copy per block;
- :mod:`~cosim_master.live.ring`: the shared-memory ring the rows go through;
- :mod:`~cosim_master.live.probes`: what a (real-time) run samples with each block;
- :mod:`~cosim_master.live.server`: the HTTP server (token, server-sent events, Stop);
- :mod:`~cosim_master.live.state`, :mod:`~cosim_master.live.grid`,
  :mod:`~cosim_master.live.profile`, :mod:`~cosim_master.live.traces`: what the page
  shows, computed in the server's process;
- :mod:`~cosim_master.live.broadcast`: newest-frame hand-over to the pages;
- :mod:`~cosim_master.live.address`: ``[HOST:]PORT``, binding, the URL;
- :mod:`~cosim_master.live.command`: the ``--live`` option of ``cosim run`` and ``cosim hil``.

Nothing is imported here, so that building the ``cosim`` parser stays cheap.
"""

__all__: list[str] = []
