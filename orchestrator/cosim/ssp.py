"""Former home of the SSP reader, writer, units and cache: a thin re-export of
:mod:`orchestrator.cosim.system.ssp_reader`, :mod:`~orchestrator.cosim.system.ssp_writer`,
:mod:`~orchestrator.cosim.system.units`, :mod:`~orchestrator.cosim.system.ssp_cache` and
:mod:`~orchestrator.cosim.system.ssp_format` (issue 19), kept while other modules move.

The one private name another module used, ``_unhold`` (tests/cosim/test_archives.py), is
public now: :func:`orchestrator.cosim.system.ssp_cache.release`.
"""

from orchestrator.cosim.system.ssp_cache import (
    CACHE_LIMIT,
    STALE_AFTER,
    cache_bound,
    cache_root,
    clean_cache,
)
from orchestrator.cosim.system.ssp_format import (
    ANNOTATION_TYPE,
    NS,
    OSP_ANNOTATION_TYPE,
    SSD_NAME,
)
from orchestrator.cosim.system.ssp_reader import (
    DEFAULT_DURATION,
    DEFAULT_STEP,
    load_ssp,
    read_ssp,
)
from orchestrator.cosim.system.ssp_writer import dumps_ssd, write_ssp
from orchestrator.cosim.system.units import Unit, parse_unit

__all__ = [
    "ANNOTATION_TYPE",
    "CACHE_LIMIT",
    "DEFAULT_DURATION",
    "DEFAULT_STEP",
    "NS",
    "OSP_ANNOTATION_TYPE",
    "SSD_NAME",
    "STALE_AFTER",
    "Unit",
    "cache_bound",
    "cache_root",
    "clean_cache",
    "dumps_ssd",
    "load_ssp",
    "parse_unit",
    "read_ssp",
    "write_ssp",
]
