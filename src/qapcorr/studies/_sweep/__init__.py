"""Implementation of :mod:`qapcorr.studies.experiments` (import from there).

* :mod:`.instances` -- instance kinds (``qaplib``, ``npz``, ``synthetic``, ``mesh-pair``), their
  registry and the cost variants;
* :mod:`.runner` -- one grid point to one row, in a worker; joblib and dask execution; the
  resumable log;
* :mod:`.tables` -- the column schema and the CSV / JSON / Parquet / DataFrame writers.
"""
