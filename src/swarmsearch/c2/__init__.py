"""Command and control: a server that flies plans on a fleet and replans in flight.

The pieces: :mod:`~swarmsearch.c2.mission` (the engine, no wall clock),
:mod:`~swarmsearch.c2.sim` (a simulated fleet), :mod:`~swarmsearch.c2.fleet` (the
backend interface), :mod:`~swarmsearch.c2.store` (SQLAlchemy persistence),
:mod:`~swarmsearch.c2.service` (missions, the ticker and the stream hub) and
:mod:`~swarmsearch.c2.app` (the FastAPI app). ``swarmsearch serve`` runs it.
"""
