"""Results on disk: the HDF5 format with provenance, labelled datasets, and the crash-safe chunk and batch stores.

The public helpers for writers and readers are exported here; studies use only these.
"""

from .chunkstore import BatchStore, batch_job_to_file, partial_dir
from .labelled import write_labelled, write_scale
from .lock import OutputLock
from .results import (H5_ERRORS, StorageError, check_sealed, check_writable, config_digest, decoded_attrs,
                      describe_file, make_dir, merge_shards, metric_specs, now, open_checked, read_results, reading,
                      versions, write_atomic, write_bytes_atomic, write_figure, write_gridded)

__all__ = ["BatchStore", "H5_ERRORS", "OutputLock", "StorageError", "batch_job_to_file", "check_sealed",
           "check_writable", "config_digest", "decoded_attrs", "describe_file", "make_dir", "merge_shards",
           "metric_specs", "now", "open_checked", "partial_dir", "read_results", "reading", "versions", "write_atomic",
           "write_bytes_atomic", "write_figure", "write_gridded", "write_labelled", "write_scale"]
