"""What observes a run's steps: the record buffer (and its memory checks) and the
progress bar. The CSV stream (:class:`orchestrator.cosim.record.CSVStream`) is a sink of
the record buffer's chunks."""

from orchestrator.cosim.observers.progress import Progress
from orchestrator.cosim.observers.record_buffer import (
    CHUNK_ROWS,
    RecordBuffer,
    SinkFailure,
    check_record_fits,
    csv_bytes,
    record_bytes,
    record_dtype,
)

__all__ = ["CHUNK_ROWS", "Progress", "RecordBuffer", "SinkFailure", "check_record_fits",
           "csv_bytes", "record_bytes", "record_dtype"]
