"""Command and control: a server that flies plans on a fleet and replans in flight.

The pieces: :mod:`~swarmsearch.c2.mission` (the engine, no wall clock of its own),
:mod:`~swarmsearch.c2.sim` (a simulated fleet), :mod:`~swarmsearch.c2.mavlink_fleet`
(real vehicles), :mod:`~swarmsearch.c2.fleet` (building fleets; the protocol they
implement is :mod:`swarmsearch.vehicles.protocol`), :mod:`~swarmsearch.c2.store`
(SQLAlchemy persistence),
:mod:`~swarmsearch.c2.service` (missions, the ticker and the stream hub) and
:mod:`~swarmsearch.c2.app` (the FastAPI app). ``swarmsearch serve`` runs it.
"""
